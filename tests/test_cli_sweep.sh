#!/usr/bin/env bash
# `veinmorph sweep --resume` end to end on an 8-case sweep of a 13 x 6 sheet (flow and shapes
# to t = 30), against one uninterrupted sweep:
#   (a) SIGINT mid-way: exit 130, the file valid and incomplete; --resume keeps every case
#       that had finished (its group untouched: same wall times), reruns the others, and
#       every dataset and attribute of every case equals the uninterrupted sweep's bit for
#       bit, wall times excepted; /summary too;
#   (b) the same after SIGKILL (no clean stop at all): every case reported finished before
#       the kill is kept;
#   (c) --resume of a finished sweep runs nothing; of a missing file, runs the sweep;
#   (d) refusals (exit 2): other --set options, a file that is not a sweep, a sweep with
#       other cases;
#   (e) progress lines carry the elapsed time and an estimate of the time left.
#   tests/test_cli_sweep.sh path/to/veinmorph   (needs /usr/bin/python3 with h5py)
set -u
vm=$(readlink -f "$1")
py=/usr/bin/python3
if ! $py -c 'import h5py, numpy' 2>/dev/null; then
    echo "skipping: /usr/bin/python3 lacks h5py or numpy"
    exit 77
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
passed=0
failed=0
ok() { passed=$((passed + 1)); }
bad() { failed=$((failed + 1)); echo "FAIL: $*" >&2; }

complete_of() {
    $py -c 'import sys, h5py; print(int(h5py.File(sys.argv[1], "r").attrs["complete"]))' "$1" 2>/dev/null ||
        echo unreadable
}

cat >base.ini <<'EOT'
[mesh]
midline = 13
half_rows = 6
[design]
family = fork
rows = 0 4
[flow]
t_end = 30
[analysis]
regression_t_min = 1
regression_t_max = 30
EOT
printf '[sweep]\nbase = base.ini\n[vary]\ndesign.ratio = 10 100 1000 3000\nmechanics.seed = 1 2\n' >sw.ini

# same A B [KEPT...]: every dataset and attribute of A equals B's (bytes; NaN equals NaN),
# wall times and provenance excepted; the cases named KEPT have in B the wall times they had
# in A.
cat >same.py <<'EOT'
import sys, h5py, numpy as np
a, b = h5py.File(sys.argv[1], 'r'), h5py.File(sys.argv[2], 'r')
kept = sys.argv[3:]
def wall(name):
    # wall times, and the provenance of the invocation that wrote the file (its time,
    # host and command line: the resumed file keeps the first invocation's)
    return name.startswith('wall_') or name in ('sweep_summary', 'created', 'host',
                                                 'command_line')
def same(x, y):
    x, y = np.asarray(x), np.asarray(y)
    return x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()
names = []
a.visit(names.append)
other = []
b.visit(other.append)
assert sorted(names) == sorted(other), 'objects differ: %s' % sorted(set(names) ^ set(other))
n = 0
for name in names + ['/']:
    oa, ob = a[name], b[name]
    if isinstance(oa, h5py.Dataset) and name != 'summary/wall_time':
        assert same(oa[()], ob[()]), 'dataset %s differs' % name
        n += 1
    assert sorted(oa.attrs) == sorted(ob.attrs), '%s: attributes differ' % name
    for k in oa.attrs:
        if not wall(k):
            assert same(oa.attrs[k], ob.attrs[k]), '%s: attribute %s differs' % (name, k)
# sweep_summary without its last entry (wall_total)
for c in a:
    if 'sweep_summary' in a[c].attrs:
        assert same(a[c].attrs['sweep_summary'][:-1], b[c].attrs['sweep_summary'][:-1]), c
print(n, 'datasets equal')
EOT
# walls_kept INTERRUPTED RESUMED CASE...: those cases' wall_total is the same in both files
cat >kept.py <<'EOT'
import sys, h5py
a, b = h5py.File(sys.argv[1], 'r'), h5py.File(sys.argv[2], 'r')
for c in sys.argv[3:]:
    assert a[c].attrs['wall_total'] == b[c].attrs['wall_total'], '%s was run again' % c
    assert int(a[c].attrs['complete']) == 1
EOT

if ! "$vm" sweep sw.ini -o full.h5 -j 1 2>full.err; then
    bad "uninterrupted sweep: $(cat full.err)"
    echo "passed $passed, failed $failed"
    exit 1
fi
# (e) every case line has the sweep's elapsed time; all but the last an estimate of the rest
if [ "$(grep -c '^\[[1-7]/8\] .*(sweep [0-9.]* s, ~[0-9.]* s left)$' full.err)" -eq 7 ] &&
    grep -q '^\[8/8\] .*(sweep [0-9.]* s)$' full.err; then ok; else bad "(e) sweep progress lines: $(cat full.err)"; fi

# interrupt SIGNAL AFTER OUT: start the sweep, signal it once AFTER cases have finished;
# sets rc and finished (the names of the cases reported finished before the signal).
interrupt() {
    local sig=$1 after=$2 out=$3
    rm -f "$out"
    "$vm" sweep sw.ini -o "$out" -j 1 2>"$out.err" &
    local pid=$!
    for _ in $(seq 1 1200); do
        grep -q "^\[$after/8\]" "$out.err" 2>/dev/null && break
        kill -0 $pid 2>/dev/null || break
        sleep 0.05
    done
    sleep 0.2 # into the next case
    kill -s "$sig" $pid
    wait $pid
    rc=$?
    finished=$(sed -n 's/^\[[0-9]*\/8\] \([^ ]*\) .*converged.*/\1/p' "$out.err")
}

# (a) SIGINT after two cases, then --resume
interrupt INT 2 int.h5
n_fin=$(echo "$finished" | grep -c .)
if [ "$rc" -eq 130 ] && [ "$(complete_of int.h5)" = 0 ] && [ "$n_fin" -ge 2 ] && [ "$n_fin" -lt 8 ]; then
    ok
else
    bad "(a) SIGINT: exit $rc, complete $(complete_of int.h5), $n_fin cases finished"
fi
cp int.h5 int_before.h5
if ! "$vm" sweep sw.ini -o int.h5 -j 1 --resume 2>resume.err; then
    bad "(a) --resume: $(cat resume.err)"
else
    n_kept=$(grep -c ' kept: finished before' resume.err)
    [ "$(complete_of int.h5)" = 1 ] && [ "$n_kept" -eq "$n_fin" ] && ok ||
        bad "(a) resumed: complete $(complete_of int.h5), $n_kept kept of $n_fin finished"
    # shellcheck disable=SC2086
    $py kept.py int_before.h5 int.h5 $finished 2>kept.err && ok || bad "(a) $(tail -1 kept.err)"
    if out=$($py same.py full.h5 int.h5 2>&1); then ok; echo "(a) $out"; else bad "(a) $out"; fi
fi

# (b) SIGKILL after three cases: nothing is closed, the finished cases must still be there
interrupt KILL 3 kill.h5
n_fin=$(echo "$finished" | grep -c .)
[ "$rc" -eq 137 ] && [ "$n_fin" -ge 3 ] && ok || bad "(b) SIGKILL: exit $rc, $n_fin finished"
cp kill.h5 kill_before.h5
if ! "$vm" sweep sw.ini -o kill.h5 -j 1 --resume 2>resume.err; then
    bad "(b) --resume after SIGKILL: $(cat resume.err)"
else
    n_kept=$(grep -c ' kept: finished before' resume.err)
    [ "$(complete_of kill.h5)" = 1 ] && [ "$n_kept" -ge "$n_fin" ] && ok ||
        bad "(b) resumed: complete $(complete_of kill.h5), $n_kept kept, $n_fin had finished"
    # shellcheck disable=SC2086
    $py kept.py kill_before.h5 kill.h5 $finished 2>kept.err && ok || bad "(b) $(tail -1 kept.err)"
    if out=$($py same.py full.h5 kill.h5 2>&1); then ok; echo "(b) $out"; else bad "(b) $out"; fi
fi

# (c) a finished sweep resumes to itself without running a case; a missing file is made
cp full.h5 again.h5
if "$vm" sweep sw.ini -o again.h5 --resume 2>again.err && [ "$(grep -c ' kept: ' again.err)" -eq 8 ] &&
    ! grep -q 'converged' again.err && $py same.py full.h5 again.h5 >/dev/null 2>&1; then ok; else
    bad "(c) resume of a finished sweep: $(cat again.err)"
fi
if "$vm" sweep sw.ini -o fresh.h5 -q --resume 2>fresh.err && $py same.py full.h5 fresh.h5 >/dev/null 2>&1; then
    ok
else
    bad "(c) --resume without a file: $(cat fresh.err)"
fi

# (d) refusals, each one line and exit 2, the file left as it was
refuse() { # name needle args...
    local name=$1 needle=$2
    shift 2
    cp int_before.h5 r.h5
    "$vm" sweep "$@" -o r.h5 --resume -q 2>r.err
    local rc=$?
    if [ "$rc" -eq 2 ] && [ "$(wc -l <r.err)" -eq 1 ] && grep -qF -- "$needle" r.err &&
        cmp -s r.h5 int_before.h5; then ok; else bad "(d) $name: exit $rc: $(cat r.err)"; fi
}
refuse "other --set" "same --set" sw.ini --set flow.Rp=0.01
printf '[sweep]\nbase = base.ini\n[vary]\ndesign.ratio = 10 100 1000 5000\nmechanics.seed = 1 2\n' >other.ini
refuse "other cases" "does not make" other.ini
printf '[sweep]\nbase = base.ini\n[vary]\ndesign.ratio = 10 100\n' >fewer.ini
refuse "fewer cases" "fewer.ini makes 2" fewer.ini
"$vm" run base.ini -o run.h5 -q --set flow.t_end=2 2>/dev/null
cp run.h5 r.h5
"$vm" sweep sw.ini -o r.h5 --resume -q 2>r.err
rc=$?
[ "$rc" -eq 2 ] && grep -q "not a sweep file" r.err && cmp -s r.h5 run.h5 && ok ||
    bad "(d) a run file: exit $rc: $(cat r.err)"

echo "cli_sweep: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
