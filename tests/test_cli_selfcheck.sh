#!/usr/bin/env bash
# What the command line says about a shape that passes through itself: `veinmorph run` of
# fork_c to t = 14 (which does, issue 12) ends with one warning line, even with --quiet,
# whose count and times are those of /shape/self_intersections in the file; `veinmorph info`
# says so on its second line; a run that does not self-intersect says nothing of the kind.
#   tests/test_cli_selfcheck.sh path/to/veinmorph   (VM_SOURCE_DIR: the source tree)
# Skips (exit 77) without /usr/bin/python3 and h5py, which read the file back.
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

if "$vm" run "$src/experiments/fork_c.ini" --set flow.t_end=14 -o "$tmp/fc.h5" --quiet \
    >"$tmp/out" 2>"$tmp/err"; then ok; else bad "fork_c run failed"; cat "$tmp/err" >&2; fi
# The line the file implies: N times with crossings, the first and last of them.
want=$("$py" - "$tmp/fc.h5" <<'PY'
import sys, h5py
with h5py.File(sys.argv[1], "r") as f:
    c = f["shape/self_intersections"][...]
    t = f["flow/time"][...][: len(c)]
    hit = t[c > 0]
    if len(hit):
        print("warning: the sheet intersects itself at %d output times (t = %g..%g): "
              "not a physical shape" % (len(hit), hit[0], hit[-1]))
PY
)
if [ -n "$want" ] && [ "$(cat "$tmp/err")" = "$want" ]; then ok; else
    bad "stderr of the fork_c run is not the one line '$want'"; cat "$tmp/err" >&2; fi
n=$(echo "$want" | sed -n 's/.* at \([0-9]*\) output times.*/\1/p')
if "$vm" info "$tmp/fc.h5" >"$tmp/info" 2>&1 &&
    sed -n 2p "$tmp/info" | grep -q "SELF-INTERSECTING: the sheet passes through itself at $n output times" &&
    grep -q "^  self_intersecting_times = $n$" "$tmp/info"; then ok; else
    bad "veinmorph info does not report $n self-intersecting times"; head -3 "$tmp/info" >&2; fi

# A small run that stays smooth: no warning, no such line in info.
printf '[mesh]\nmidline = 9\nhalf_rows = 4\n[design]\nfamily = fork\nrows = 0 4\n[flow]\nt_end = 5\n[analysis]\nregression_t_min = 1\nregression_t_max = 5\n' >"$tmp/small.ini"
if "$vm" run "$tmp/small.ini" -o "$tmp/small.h5" --quiet >"$tmp/out" 2>"$tmp/err" &&
    ! [ -s "$tmp/err" ]; then ok; else bad "small run: unexpected stderr"; cat "$tmp/err" >&2; fi
if "$vm" info "$tmp/small.h5" >"$tmp/info" 2>&1 && ! grep -q "SELF-INTERSECTING" "$tmp/info" &&
    grep -q "^  self_intersecting_times = 0$" "$tmp/info"; then ok; else
    bad "info of the small run"; head -3 "$tmp/info" >&2; fi

echo "cli_selfcheck: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
