#!/usr/bin/env bash
# [mechanics] contact = barrier end to end (issue 12). fork_c to t = 14 crosses itself at
# t = 7..14 without contact; with the barrier: no crossing and a positive gap at every output
# time, every shape converged, energy = stretch + bend + contact with the contact part
# positive where the roll closes, and the shapes before any pair enters the gap (t <= 5) bit
# for bit those of contact = none; `veinmorph info` reports the contact energy. Bad input
# (negative, zero or too large gap, an unknown name, the barrier with L-BFGS, kappa = 0
# without a gap): exit 2, one line on stderr naming what is wrong, no result file.
#   tests/test_cli_contact.sh path/to/veinmorph   (VM_SOURCE_DIR: the source tree)
# Skips (exit 77) without /usr/bin/python3 and h5py, which read the files back.
set -u
vm=$(readlink -f "$1")
src=${VM_SOURCE_DIR:-$(cd "$(dirname "$0")/.." && pwd)}
py=/usr/bin/python3
if ! [ -x "$py" ] || ! "$py" -c 'import h5py' 2>/dev/null; then
    echo "skip: $py cannot import h5py"
    exit 77
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
passed=0
failed=0
ok() { passed=$((passed + 1)); }
bad() { failed=$((failed + 1)); echo "FAIL: $*" >&2; }

fc="$src/experiments/fork_c.ini"
for c in none barrier; do
    if "$vm" run "$fc" --set flow.t_end=14 --set mechanics.contact=$c -o "$tmp/$c.h5" \
        --quiet >"$tmp/out" 2>"$tmp/err_$c"; then ok; else
        bad "fork_c contact = $c failed"; cat "$tmp/err_$c" >&2; fi
done
# Without contact the run warns of its crossings; with the barrier it says nothing.
if grep -q "intersects itself" "$tmp/err_none"; then ok; else bad "contact = none: no warning"; fi
if ! [ -s "$tmp/err_barrier" ]; then ok; else bad "barrier: stderr"; cat "$tmp/err_barrier" >&2; fi
if "$py" - "$tmp/none.h5" "$tmp/barrier.h5" <<'PY'; then ok; else bad "file checks"; fi
import sys, h5py, numpy as np
fails = []
def need(c, what):
    if not c:
        fails.append(what)
with h5py.File(sys.argv[1], "r") as n, h5py.File(sys.argv[2], "r") as b:
    sn, sb = n["shape"], b["shape"]
    need(np.all(sn["self_intersections"][7:15] > 0), "contact = none crosses at t = 7..14")
    need("energy_contact" not in sn, "no contact energy without contact")
    need(np.all(sb["self_intersections"][...] == 0), "barrier: no crossing")
    need(np.all(sb["min_gap"][...] > 0), "barrier: positive gap")
    need(np.all(sb["converged"][...] == 1), "barrier: every shape converged")
    ec = sb["energy_contact"][...]
    e, es, eb = sb["energy"][...], sb["energy_stretch"][...], sb["energy_bend"][...]
    need(np.all(ec >= 0) and ec[7:15].max() > 0, "contact energy positive where the roll closes")
    need(np.allclose(e, es + eb + ec, rtol=1e-14, atol=0), "energy = stretch + bend + contact")
    need(np.all((sb["contact_pairs"][...] > 0) == (ec > 0)), "pairs within the gap <=> energy")
    need(sb.attrs["contact"] in ("barrier", b"barrier"), "contact attribute")
    need(abs(sb.attrs["contact_gap"] - 2 * np.sqrt(2 * 0.093636)) < 1e-12, "gap = h")
    first = int(np.argmax(ec > 0))
    need(first >= 5, "no contact before t = 5 (first at %d)" % first)
    need(np.array_equal(sn["positions"][:first], sb["positions"][:first]),
         "before contact the shapes are those of contact = none, bit for bit")
    need(b.attrs["contact_times"] == np.count_nonzero(ec > 0), "contact_times")
    need(b.attrs["max_energy_contact"] == ec.max(), "max_energy_contact")
for f in fails:
    print("  not:", f, file=sys.stderr)
sys.exit(1 if fails else 0)
PY
if "$vm" info "$tmp/barrier.h5" >"$tmp/info" 2>&1 &&
    grep -q "contact = barrier: pairs within the gap at [1-9][0-9]* output times, contact energy at most" "$tmp/info" &&
    grep -q "^/shape/energy_contact  (15)" "$tmp/info"; then ok; else
    bad "info does not report the contact energy"; head -5 "$tmp/info" >&2; fi
if "$vm" info "$tmp/none.h5" >"$tmp/info" 2>&1 && ! grep -q "contact = barrier: pairs" "$tmp/info"; then
    ok; else bad "info of a contact-free run mentions contact"; fi

# expect_fail NAME NEEDLE args...: exit 2, one line on stderr holding NEEDLE, no file.
expect_fail() {
    local name=$1 needle=$2
    shift 2
    rm -f "$tmp/e.h5"
    "$vm" run "$fc" --set flow.t_end=1 -o "$tmp/e.h5" --quiet "$@" >/dev/null 2>"$tmp/err"
    local rc=$?
    if [ "$rc" -eq 2 ] && [ "$(wc -l <"$tmp/err")" -eq 1 ] && grep -qF -- "$needle" "$tmp/err" &&
        ! [ -e "$tmp/e.h5" ]; then ok; else
        bad "$name: rc $rc, stderr: $(cat "$tmp/err")"; fi
}
B="--set mechanics.contact=barrier"
expect_fail "negative gap" "mechanics.contact_gap=-0.5: must be > 0" $B --set mechanics.contact_gap=-0.5
expect_fail "zero gap" "mechanics.contact_gap=0: must be > 0" $B --set mechanics.contact_gap=0
expect_fail "gap beyond the sheet" "contact_gap = 2 must be below 1.73205" $B --set mechanics.contact_gap=2
expect_fail "unknown contact" "unknown name (allowed: none, barrier)" --set mechanics.contact=penalty
expect_fail "barrier with lbfgs" "contact = barrier needs minimizer = newton" $B --set mechanics.minimizer=lbfgs
expect_fail "no thickness" "which kappa = 0 makes 0; set contact_gap" $B --set mechanics.kappa=0

echo "cli_contact: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
