#!/usr/bin/env bash
# Stable shapes, end to end: uniform_a to t = 6, whose old path (mechanics.escape = false)
# stops at a saddle at t = 6. With escape = false the file's /shape/stable says 0 there and 1
# before, /shape/lowest_eigenvalue is negative there, `veinmorph run` ends with one warning
# line naming that time (even with --quiet) and `veinmorph info` says UNSTABLE; with the
# default (escape = true) every time is stable, t = 0..5 are bit-identical to the old path,
# the energy at t = 6 is lower than the saddle's, and nothing is said.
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

# The files: stable 1 at t = 0..5 in both, 0 at t = 6 only in the old one; the new one lower
# in energy there, the same before.
if "$py" - "$tmp/old.h5" "$tmp/new.h5" <<'PY'
import sys, h5py, numpy as np
a, b = h5py.File(sys.argv[1], "r"), h5py.File(sys.argv[2], "r")
sa, sb = a["shape/stable"][...], b["shape/stable"][...]
ea, eb = a["shape/energy"][...], b["shape/energy"][...]
la, lb = a["shape/lowest_eigenvalue"][...], b["shape/lowest_eigenvalue"][...]
assert list(sa) == [1] * 6 + [0], sa
assert list(sb) == [1] * 7, sb
assert np.all(a["shape/converged"][...] == 1) and np.all(b["shape/converged"][...] == 1)
assert la[6] < -1e-9, la[6]
assert not np.any(lb < -1e-9), lb
assert eb[6] < ea[6], (eb[6], ea[6])
assert a["shape/positions"][:6].tobytes() == b["shape/positions"][:6].tobytes()
assert a.attrs["unstable_times"] == 1 and a.attrs["unstable_t_first"] == 6
assert b.attrs["unstable_times"] == 0 and b.attrs["escapes"] >= 1
print("old t = 6: E = %.10g, lowest eigenvalue %.4g; new: E = %.10g, %d escapes"
      % (ea[6], la[6], eb[6], b.attrs["escapes"]))
PY
then ok; else bad "the files' stability records"; fi

want="warning: the shape is an unstable equilibrium (a saddle) at 1 output times (t = 6..6, /shape/stable = 0): not a state a real sheet keeps; mechanics.escape = true leaves saddles"
if [ "$(cat "$tmp/err_old")" = "$want" ]; then ok; else
    bad "stderr of the escape = false run is not the one warning line"; cat "$tmp/err_old" >&2; fi
if ! [ -s "$tmp/err_new" ]; then ok; else bad "default run: unexpected stderr"; cat "$tmp/err_new" >&2; fi
if "$vm" info "$tmp/old.h5" >"$tmp/info" 2>&1 &&
    sed -n 2p "$tmp/info" | grep -q "UNSTABLE: the shape is an unstable equilibrium (a saddle) at 1 output times" &&
    grep -q "^  unstable_times = 1$" "$tmp/info"; then ok; else
    bad "veinmorph info does not report the unstable time"; head -3 "$tmp/info" >&2; fi
if "$vm" info "$tmp/new.h5" >"$tmp/info" 2>&1 && ! grep -q "UNSTABLE" "$tmp/info" &&
    grep -q "^  unstable_times = 0$" "$tmp/info"; then ok; else
    bad "info of the default run"; head -3 "$tmp/info" >&2; fi

echo "cli_stable: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
