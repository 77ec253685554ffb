#!/usr/bin/env bash
# Stable shapes, end to end: uniform_a to t = 6, whose path without the escape
# (mechanics.escape = false) meets saddles (since Newton holds the stability test's factor
# between solves, at t = 1, 2 and 6; before, at t = 6 only). With escape = false the file's
# /shape/stable says 0 at those times and 1 at the others, /shape/lowest_eigenvalue is
# negative there, `veinmorph run` ends with one warning line naming their number and range
# (even with --quiet) and `veinmorph info` says UNSTABLE; with the default (escape = true)
# every time is stable, the times before the first saddle are bit-identical to the old path,
# the energy at the first saddle's time is lower than the saddle's, and nothing is said.
#   tests/test_cli_stable.sh path/to/veinmorph   (VM_SOURCE_DIR: the source tree)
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

if "$vm" run "$src/experiments/uniform_a.ini" --set flow.t_end=6 --set mechanics.escape=false \
    -o "$tmp/old.h5" --quiet >"$tmp/out" 2>"$tmp/err_old"; then ok; else
    bad "uniform_a run (escape = false) failed"; cat "$tmp/err_old" >&2; fi
if "$vm" run "$src/experiments/uniform_a.ini" --set flow.t_end=6 -o "$tmp/new.h5" --quiet \
    >"$tmp/out" 2>"$tmp/err_new"; then ok; else
    bad "uniform_a run (default) failed"; cat "$tmp/err_new" >&2; fi

# The files: the old one stable (1) except at its saddles (0, lowest eigenvalue below
# -1e-9), the times the old file's attributes name; the new one stable throughout, the
# same bits before the first saddle and lower in energy there.
if "$py" - "$tmp/old.h5" "$tmp/new.h5" >"$tmp/saddles" <<'PY'
import sys, h5py, numpy as np
a, b = h5py.File(sys.argv[1], "r"), h5py.File(sys.argv[2], "r")
sa, sb = a["shape/stable"][...], b["shape/stable"][...]
ea, eb = a["shape/energy"][...], b["shape/energy"][...]
la, lb = a["shape/lowest_eigenvalue"][...], b["shape/lowest_eigenvalue"][...]
saddles = np.where(sa == 0)[0]
assert len(saddles) >= 1 and np.all((sa == 0) | (sa == 1)), sa
assert list(saddles) == list(np.where(la < -1e-9)[0]), (sa, la)
tu = saddles[0]
assert list(sb) == [1] * 7, sb
assert np.all(a["shape/converged"][...] == 1) and np.all(b["shape/converged"][...] == 1)
assert not np.any(lb < -1e-9), lb
assert eb[tu] < ea[tu], (eb[tu], ea[tu])
assert a["shape/positions"][:tu].tobytes() == b["shape/positions"][:tu].tobytes()
assert a.attrs["unstable_times"] == len(saddles) and a.attrs["unstable_t_first"] == tu
assert a.attrs["unstable_t_last"] == saddles[-1]
assert b.attrs["unstable_times"] == 0 and b.attrs["escapes"] >= 1
print(len(saddles), tu, saddles[-1])
print("old t = %d: E = %.10g, lowest eigenvalue %.4g; new: E = %.10g, %d escapes"
      % (tu, ea[tu], la[tu], eb[tu], b.attrs["escapes"]), file=sys.stderr)
PY
then ok; else bad "the files' stability records"; fi
read -r n_saddles t_first t_last <"$tmp/saddles"

want="warning: the shape is an unstable equilibrium (a saddle) at ${n_saddles:-?} output times (t = ${t_first:-?}..${t_last:-?}, /shape/stable = 0): not a state a real sheet keeps; mechanics.escape = true leaves saddles"
if [ "$(cat "$tmp/err_old")" = "$want" ]; then ok; else
    bad "stderr of the escape = false run is not the one warning line"; cat "$tmp/err_old" >&2; fi
if ! [ -s "$tmp/err_new" ]; then ok; else bad "default run: unexpected stderr"; cat "$tmp/err_new" >&2; fi
if "$vm" info "$tmp/old.h5" >"$tmp/info" 2>&1 &&
    sed -n 2p "$tmp/info" | grep -q "UNSTABLE: the shape is an unstable equilibrium (a saddle) at ${n_saddles:-?} output times" &&
    grep -q "^  unstable_times = ${n_saddles:-?}$" "$tmp/info"; then ok; else
    bad "veinmorph info does not report the unstable time"; head -3 "$tmp/info" >&2; fi
if "$vm" info "$tmp/new.h5" >"$tmp/info" 2>&1 && ! grep -q "UNSTABLE" "$tmp/info" &&
    grep -q "^  unstable_times = 0$" "$tmp/info"; then ok; else
    bad "info of the default run"; head -3 "$tmp/info" >&2; fi

echo "cli_stable: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
