#!/usr/bin/env bash
# `veinmorph design` end to end on an 11 x 4 mesh (79 nodes), so that the whole script stays
# well under a minute on 2 cores:
#   (a) a search writes the best layout as a design file and a scene that `veinmorph run`
#       accepts, and that run's K reproduces the reported relative error (recomputed here
#       with h5py from the run's own file, not read from the design output);
#   (b) SIGINT during a search: exit non-zero (not a signal death), a readable file with
#       complete = 0, and every finished trial in /trials (the count the run reports);
#   (c) --resume continues it to a complete file that keeps the interrupted trials as they
#       were and ends where an uninterrupted search ends;
#   (d) bad input (unknown algorithm, empty bounds, target with the wrong node count, zero
#       target): non-zero exit, exactly one line on stderr naming the problem, no output;
#   (e) analysis/plot_inverse.py draws the three figures of (a)'s output (PNG, > 10 kB each)
#       and refuses a run's result file, which is not a design output, in one line;
#   (f) the edges space with LD_MMA and continuation descends, keeps the cost, logs the
#       gradients, and its best per-edge resistances rerun to the reported error;
#   (g) the metric prestage logs its trials first (stage 1), the search starts at its best,
#       and --resume of a log cut inside the prestage ends with the same trials;
#   (h) a CPU budget (max_cpu) stops the search as max_time does, with a complete log;
#   (i) start = library runs the folder's layouts first (stage 2) and starts at the best;
#       --resume of a log cut inside that stage ends with the same trials.
#   tests/test_cli_design.sh path/to/veinmorph
set -u
vm=$(readlink -f "$1")
src_dir=$(cd "$(dirname "$0")/.." && pwd)
py=/usr/bin/python3
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
passed=0
failed=0
ok() { passed=$((passed + 1)); }
bad() { failed=$((failed + 1)); echo "FAIL: $*" >&2; }

complete_of() {
    $py -c "import h5py,sys; print(int(h5py.File(sys.argv[1],'r').attrs['complete']))" "$1" \
        2>/dev/null || echo unreadable
}

# The forward scene: tiny mesh, a fork with rows 0 2 4; the sheet buckles at t = 5.
cat >tiny.ini <<'EOF'
[mesh]
midline = 11
half_rows = 4
[flow]
t_end = 10
[design]
family = fork
spine = true
rows = 0 2 4
[output]
store = relative_fluid gaussian_curvature
EOF
if ! "$vm" run tiny.ini -o target.h5 -q 2>run.err; then
    bad "veinmorph run tiny.ini: $(cat run.err)"
    echo "cli_design: $passed passed, $failed failed"
    exit 1
fi

# ---- (a) search, then run the best layout and recompute its error ----
# row_spacing >= 3 keeps the target's own layout (spacing 2) out of reach, so the error is
# neither 0 nor the trivial 1 of an unbuckled sheet.
cat >fam.ini <<'EOF'
[scene]
file = tiny.ini
[target]
source = file
file = target.h5
times = 6
[search]
space = family
family = fork
algorithm = GN_CRS2_LM
starts = 2
max_evals = 20
seed = 2
[bounds]
row_spacing = 3 5
[output]
forward = true
EOF
if ! "$vm" design fam.ini -o fam.h5 -j 2 -q 2>design.err; then
    bad "(a) design exited non-zero: $(cat design.err)"
elif [ "$(complete_of fam.h5)" != 1 ]; then
    bad "(a) fam.h5 not complete"
elif [ ! -f fam_best.ini ] || [ ! -f fam_best_scene.ini ]; then
    bad "(a) fam_best.ini or fam_best_scene.ini missing"
elif ! "$vm" run fam_best_scene.ini -o rerun.h5 -q 2>rerun.err; then
    bad "(a) veinmorph run of the best scene failed: $(cat rerun.err)"
else
    # The error of the rerun's K at t = 6 against the stored target, over interior nodes,
    # must equal the reported best objective and the per-time error, and be the smallest
    # objective in the trial log.
    if msg=$($py - <<'EOF' 2>&1
import h5py, numpy as np
d = h5py.File('fam.h5', 'r'); r = h5py.File('rerun.h5', 'r')
interior = d['/mesh/boundary'][:] == 0
Kt = d['/target/gaussian_curvature'][0]
row = np.flatnonzero(np.abs(r['/flow/time'][:] - 6.0) < 1e-9)
assert row.size == 1, 'no t = 6 row in the rerun'
K = r['/shape/gaussian_curvature'][row[0]]
e = np.linalg.norm((K - Kt)[interior]) / np.linalg.norm(Kt[interior])
obj = float(d['/best'].attrs['objective'])
assert 0.01 < e < 0.999, 'error %g is trivial: the test would not see a wrong layout' % e
assert abs(e - obj) <= 1e-9 * obj, 'rerun error %.12g, reported %.12g' % (e, obj)
assert abs(d['/best/error'][0] - obj) <= 1e-12 * obj
assert abs(d['/best'].attrs['objective'] - d['/trials/objective'][:].min()) == 0
assert abs(float(d['/forward'].attrs['objective']) - e) <= 1e-9 * e
print('%.6g' % e)
EOF
); then ok; echo "(a) rerun error $msg = reported"; else bad "(a) $msg"; fi
fi

# ---- (e) the figures of a design output ----
if [ -f fam.h5 ] && [ -f rerun.h5 ]; then
    if ! $py "$src_dir/analysis/plot_inverse.py" fam.h5 -o figs >plot.out 2>plot.err; then
        bad "(e) plot_inverse.py failed: $(cat plot.err)"
    else
        for fig in figs_maps.png figs_objective.png figs_layout.png; do
            if [ "$(head -c 4 "$fig" 2>/dev/null | od -An -c | tr -d ' ')" != "211PNG" ]; then
                bad "(e) $fig is missing or not a PNG"
            elif [ "$(stat -c %s "$fig")" -le 10240 ]; then
                bad "(e) $fig is only $(stat -c %s "$fig") bytes"
            else
                ok
            fi
        done
    fi
    if $py "$src_dir/analysis/plot_inverse.py" rerun.h5 -o notdesign >plot.out 2>plot.err; then
        bad "(e) plot_inverse.py accepted a run's result file"
    elif [ "$(wc -l <plot.err)" -ne 1 ] || ! grep -q "not a veinmorph design output" plot.err; then
        bad "(e) plot_inverse.py on a run's file: want one line, got: $(cat plot.err)"
    else
        ok
    fi
fi

# ---- (b) SIGINT during a search ----
# Segments (8 parameters) with a global algorithm: few cache hits, ~120 forward
# evaluations, several seconds; interrupted after about one.
cat >seg.ini <<'EOF'
[scene]
file = tiny.ini
[target]
source = file
file = target.h5
times = 6
[search]
space = segments
segments = 2
algorithm = GN_CRS2_LM
starts = 2
max_evals = 60
seed = 4
[output]
forward = true
EOF
"$vm" design seg.ini -o full.h5 -j 2 -q 2>full.err || bad "(c) uninterrupted run: $(cat full.err)"
"$vm" design seg.ini -o seg.h5 -j 2 2>seg.err &
pid=$!
for _ in $(seq 1 100); do
    [ -f seg.h5 ] && break
    sleep 0.05
done
sleep 1
kill -INT "$pid"
wait "$pid"
rc=$?
if [ "$rc" -ne 130 ]; then
    bad "(b) exit status $rc after SIGINT (want 130: stopped on SIGINT, trials kept): $(tail -3 seg.err)"
elif [ "$(complete_of seg.h5)" != 0 ]; then
    bad "(b) seg.h5: complete = $(complete_of seg.h5), want 0"
elif ! grep -q '^stopped' seg.err; then
    bad "(b) no 'stopped' summary on stderr: $(tail -3 seg.err)"
elif ! grep -qE '^trial [0-9]+/120 .* [0-9.]+ s, ~[0-9.]+ (s|min [0-9]+ s|h [0-9]+ min) left$' seg.err; then
    bad "(b) no progress line with the time left (trial N/120 ... left): $(head -3 seg.err)"
else
    if msg=$($py - <<'EOF' 2>&1
import h5py, numpy as np
d = h5py.File('seg.h5', 'r'); t = d['/trials']
n = t['eval'].shape[0]
assert 0 < n < 120, '%d trials: the interruption came too late or too early' % n
for c in t: assert t[c].shape[0] >= n, 'column %s shorter than eval' % c
assert int(d['/best'].attrs['n_evals']) == n, 'log %d rows, run reported %d' % (n, d['/best'].attrs['n_evals'])
assert int(d['/best'].attrs['stopped']) == 1
pairs = set(zip(t['start'][:n], t['eval'][:n]))
assert len(pairs) == n, 'a (start, eval) pair logged twice'
assert np.all(np.isfinite(t['objective'][:n]))
print(n)
EOF
); then ok; n_int=$msg; echo "(b) $n_int trials kept after SIGINT"; else bad "(b) $msg"; n_int=0; fi
fi

# ---- (c) --resume to the end ----
cp seg.h5 interrupted.h5 2>/dev/null
if ! "$vm" design seg.ini -o seg.h5 -j 2 -q --resume 2>resume.err; then
    bad "(c) --resume exited non-zero: $(cat resume.err)"
elif [ "$(complete_of seg.h5)" != 1 ]; then
    bad "(c) resumed file not complete"
else
    if msg=$($py - "$n_int" <<'EOF' 2>&1
import sys, h5py, numpy as np
n_int = int(sys.argv[1])
a = h5py.File('interrupted.h5', 'r')['/trials']; d = h5py.File('seg.h5', 'r')
f = h5py.File('full.h5', 'r')
t = d['/trials']; n = t['eval'].shape[0]
assert n_int > 0 and n > n_int, 'resumed log has %d rows, interrupted %d' % (n, n_int)
for c in ('start', 'eval', 'params', 'objective'):
    assert np.array_equal(t[c][:n_int], a[c][:n_int]), 'interrupted rows changed (%s)' % c
assert int(d['/best'].attrs['n_replayed']) == n_int
assert n == f['/trials/eval'].shape[0], 'resumed %d trials, uninterrupted %d' % (n, f['/trials/eval'].shape[0])
bo, fo = float(d['/best'].attrs['objective']), float(f['/best'].attrs['objective'])
assert bo == fo, 'resumed best %.12g, uninterrupted %.12g' % (bo, fo)
assert np.array_equal(d['/best/params'][:], f['/best/params'][:])
EOF
); then ok; else bad "(c) $msg"; fi
fi

# ---- (f) the edges space with a gradient algorithm ----
# Start from a fork with rows 0 2 (its sheet buckles at t = 10 on this mesh; from a layout
# whose sheet stays flat, K and its gradient vanish and a gradient search cannot move), the
# target is rows 0 2 4. The best layout's resistances rerun through `veinmorph run` to the
# reported full-path error.
sed 's/^rows = 0 2 4$/rows = 0 2/' tiny.ini >start02.ini
cat >edges.ini <<'EOF'
[scene]
file = start02.ini
[target]
source = file
file = target.h5
times = 10
[search]
space = edges
algorithm = LD_MMA
start = scene
continuation = true
verify_every = 5
starts = 2
max_evals = 25
[output]
forward = true
EOF
if ! "$vm" design edges.ini -o edges.h5 -j 2 -q 2>edges.err; then
    bad "(f) design exited non-zero: $(cat edges.err)"
elif [ ! -f edges_best_resistance.txt ] || ! grep -q '^resistance_file = edges_best_resistance.txt$' edges_best.ini; then
    bad "(f) no per-edge resistance file named by edges_best.ini"
elif ! "$vm" run edges_best_scene.ini -o edges_rerun.h5 -q 2>rerun.err; then
    bad "(f) veinmorph run of the best scene failed: $(cat rerun.err)"
else
    if msg=$($py - <<'EOF' 2>&1
import h5py, numpy as np
d = h5py.File('edges.h5', 'r'); r = h5py.File('edges_rerun.h5', 'r')
t = d['/trials']; n = t['eval'].shape[0]
E = d['/mesh/edges'].shape[0]
assert t['params'].shape == (n, E) and t['gradient'].shape == (n, E), 'one parameter per edge'
ok = np.isfinite(t['objective'][:])
assert ok.sum() > 10, 'only %d evaluations succeeded' % ok.sum()
assert np.all(np.isfinite(t['gradient_norm'][:][ok])) and np.all(t['gradient_norm'][:][ok] > 0)
first = t['objective'][0]
best = float(d['/best'].attrs['objective'])
assert best < 0.95 * first, 'the search did not descend: first %g, best %g' % (first, best)
# Cost: sum 1/sqrt(R) = E / sqrt(R0) for the best layout.
R = d['/best/resistance'][:]
assert abs(np.sum(1 / np.sqrt(R)) - E / np.sqrt(0.2)) <= 1e-9 * E / np.sqrt(0.2)
# Verifications: the first evaluation of each start follows the full path.
v = t['verified'][:]; ev = t['eval'][:]
assert np.all(v[ev == 0] == 1) and 0 < v.sum() < n
interior = d['/mesh/boundary'][:] == 0
Kt = d['/target/gaussian_curvature'][0]
row = np.flatnonzero(np.abs(r['/flow/time'][:] - 10.0) < 1e-9)
K = r['/shape/gaussian_curvature'][row[0]]
e = np.linalg.norm((K - Kt)[interior]) / np.linalg.norm(Kt[interior])
fo = float(d['/forward'].attrs['objective'])
assert abs(e - fo) <= 1e-9 * fo, 'rerun error %.12g, /forward %.12g' % (e, fo)
assert np.array_equal(r['/design/resistance'][:], R), 'the rerun read other resistances'
# Self-intersections are counted per trial; the best one's count is the rerun's at t = 10.
sx = t['self_intersections'][:]
assert np.all(sx[ok] >= 0), 'a successful trial without a self-intersection count'
b_row = int(np.argmin(np.where(ok & (v == 1), t['objective'][:], np.inf)))
assert abs(t['objective'][b_row] - best) <= 1e-12 * best, 'the best is the best verified trial'
assert sx[b_row] == r['/shape/self_intersections'][row[0]], 'count %d, rerun %d' % (sx[b_row], r['/shape/self_intersections'][row[0]])
print('first %.4g, best %.4g, rerun %.4g, %d crossings' % (first, best, e, sx[b_row]))
EOF
); then ok; echo "(f) $msg"; else bad "(f) $msg"; fi
fi

# levels = two: the same search, then a two-level layout at the ratio, scored by a full path
# and written as a design file that `veinmorph run` reproduces.
if ! "$vm" design edges.ini -o two.h5 -j 2 -q --set search.levels=two --set search.max_evals=12 2>two.err; then
    bad "(f) levels = two exited non-zero: $(cat two.err)"
elif [ ! -f two_best_two_level.ini ]; then
    bad "(f) levels = two wrote no two_best_two_level.ini"
else
    sed 's/^file = .*_best.ini$/file = two_best_two_level.ini/' two_best_scene.ini >two_level_scene.ini
    if ! "$vm" run two_level_scene.ini -o two_rerun.h5 -q 2>rerun.err; then
        bad "(f) run of the two-level layout failed: $(cat rerun.err)"
    elif msg=$($py - <<'EOF' 2>&1
import h5py, numpy as np
d = h5py.File('two.h5', 'r'); r = h5py.File('two_rerun.h5', 'r')
g = d['/best_two_level']
R = g['resistance'][:]; major = g['major'][:]
assert len(np.unique(R)) == 2 and major.sum() == int(g.attrs['n_major']) > 0, 'not two levels'
assert abs(R.max() / R.min() - 1000) <= 1e-9 * 1000, 'ratio %g' % (R.max() / R.min())
E = len(R)
assert abs(np.sum(1 / np.sqrt(R)) - E / np.sqrt(0.2)) <= 1e-9 * E / np.sqrt(0.2)
interior = d['/mesh/boundary'][:] == 0
Kt = d['/target/gaussian_curvature'][0]
row = np.flatnonzero(np.abs(r['/flow/time'][:] - 10.0) < 1e-9)
K = r['/shape/gaussian_curvature'][row[0]]
e = np.linalg.norm((K - Kt)[interior]) / np.linalg.norm(Kt[interior])
o = float(g.attrs['objective'])
assert abs(e - o) <= 1e-9 * o, 'rerun error %.12g, reported %.12g' % (e, o)
assert np.array_equal(r['/design/major'][:], major)
print('two levels: %d major edges, error %.4g (threshold %.4g)' % (major.sum(), o, g.attrs['threshold_objective']))
EOF
); then ok; echo "(f) $msg"; else bad "(f) $msg"; fi
fi

# ---- (g) the metric prestage, and --resume through it ----
# prestage = scaled: 15 evaluations of the metric model come first in /trials (stage 1), and
# the search's first evaluation is the prestage's best point; a log cut inside the prestage
# (7 of its 15 rows, complete = 0) resumes to the same trials as the uninterrupted run, with
# no prestage row twice.
pre="--set search.prestage=scaled --set search.prestage_evals=15 --set search.max_evals=8 --set search.starts=1 --set search.move_limit=0.2"
if ! "$vm" design edges.ini -o pre.h5 -j 2 -q $pre 2>pre.err; then
    bad "(g) prestage design exited non-zero: $(cat pre.err)"
elif ! cp pre.h5 cut.h5 || ! $py - <<'EOF' 2>cut.err
import h5py
f = h5py.File('cut.h5', 'r+')
for name, d in f['/trials'].items():
    d.resize(7, axis=0)
f.attrs['complete'] = 0
EOF
then
    bad "(g) cutting the log: $(cat cut.err)"
elif ! "$vm" design edges.ini -o cut.h5 -j 2 -q $pre --resume 2>resume.err; then
    bad "(g) --resume of a log cut in the prestage: $(cat resume.err)"
elif msg=$($py - <<'EOF' 2>&1
import h5py, numpy as np
d = h5py.File('pre.h5', 'r'); c = h5py.File('cut.h5', 'r')
t = d['/trials']; st = t['stage'][:]
assert d['/search'].attrs['prestage'] in (b'scaled', 'scaled'), d['/search'].attrs['prestage']
assert float(d['/search'].attrs['move_limit']) == 0.2
assert np.array_equal(st[:15], np.ones(15)) and np.all(st[15:] == 0) and len(st) > 15, st
obj = t['objective'][:]; x = t['params'][:]
b = int(np.argmin(obj[:15]))
assert np.array_equal(x[15], x[b]), 'the search does not start at the prestage best'
assert np.all(np.isfinite(t['gradient_norm'][:15])), 'prestage rows without gradients'
# The search is the full model: its first evaluation follows the full path.
assert t['verified'][15] == 1 and obj[15] != obj[b]
assert int(c.attrs['complete']) == 1
ct = c['/trials']
assert np.array_equal(ct['stage'][:], st), 'resumed stages differ'
assert np.array_equal(ct['objective'][:], obj), 'resumed objectives differ'
assert float(c['/best'].attrs['objective']) == float(d['/best'].attrs['objective'])
print('prestage best %.4g (metric), search from it %.4g, best %.4g; resumed identically' % (obj[b], obj[15], float(d['/best'].attrs['objective'])))
EOF
); then ok; echo "(g) $msg"; else bad "(g) $msg"; fi

# prestage_mix: start 0 begins at the prestage's best, start 1 at the uniform network itself.
if ! "$vm" design edges.ini -o mix.h5 -j 2 -q --set search.start=uniform --set search.prestage=metric --set search.prestage_evals=6 --set search.prestage_mix=true --set search.starts=2 --set search.max_evals=2 2>mix.err; then
    bad "(g) prestage_mix: $(cat mix.err)"
elif msg=$($py - <<'EOF' 2>&1
import h5py, numpy as np
t = h5py.File('mix.h5', 'r')['/trials']
st = t['stage'][:]; s = t['start'][:]; ev = t['eval'][:]; x = t['params'][:]; o = t['objective'][:]
pre = np.flatnonzero(st == 1)
assert len(pre) == 6, 'prestage rows %d' % len(pre)
b = pre[np.argmin(o[pre])]
r0 = np.flatnonzero((st == 0) & (s == 0) & (ev == 0))[0]
r1 = np.flatnonzero((st == 0) & (s == 1) & (ev == 0))[0]
assert np.array_equal(x[r0], x[b]), 'start 0 is not the prestage best'
assert np.all(x[r1] == 0), 'start 1 is not the uniform network'
print('prestage_mix: start 0 at the prestage best, start 1 at the uniform network')
EOF
); then ok; echo "(g) $msg"; else bad "(g) $msg"; fi

# ---- (h) the CPU budget: max_cpu stops the search as max_time does ----
# A budget of 1.5 CPU seconds (all threads) with evaluations to spare: exit status 1 as for
# max_time, complete = 0, /best stopped = 1 with its CPU figure past the budget, every trial
# logged, and the best layout still written and run (/forward).
for lim in cpu time; do
    "$vm" design edges.ini -o lim_$lim.h5 -j 2 -q --set search.max_$lim=1.5 \
        --set search.max_evals=100000 --set search.start=uniform --set search.xtol_rel=0 \
        --set search.restart=true 2>lim_$lim.err
    echo $? >lim_$lim.rc
done
if [ "$(cat lim_cpu.rc)" != 1 ] || [ "$(cat lim_time.rc)" != 1 ]; then
    bad "(h) exit status max_cpu $(cat lim_cpu.rc), max_time $(cat lim_time.rc) (want 1 for both): $(tail -2 lim_cpu.err)"
elif msg=$($py - <<'EOF' 2>&1
import h5py, numpy as np
for lim in ('cpu', 'time'):
    d = h5py.File('lim_%s.h5' % lim, 'r'); b = d['/best']; t = d['/trials']
    n = t['eval'].shape[0]
    assert int(d.attrs['complete']) == 0, lim
    assert int(b.attrs['stopped']) == 1, lim
    assert int(b.attrs['n_evals']) == n and n > 2, '%s: log %d rows, run %d' % (lim, n, b.attrs['n_evals'])
    for c in t: assert t[c].shape[0] == n, 'column %s' % c
    assert np.isfinite(float(d['/forward'].attrs['objective'])), lim
    assert float(d['/search'].attrs['max_' + lim]) == 1.5
    if lim == 'cpu':
        cpu = float(b.attrs['cpu'])
        # the budget ends the search after the evaluations in flight: past 1.5 s, by little
        assert 1.5 <= cpu < 4.0, 'CPU %.3f s for a budget of 1.5 s' % cpu
c = h5py.File('lim_cpu.h5', 'r')['/best'].attrs; w = h5py.File('lim_time.h5', 'r')['/best'].attrs
print('max_cpu = 1.5: stopped after %d evaluations, CPU %.2f s; max_time = 1.5: %d evaluations' % (
    c['n_evals'], c['cpu'], w['n_evals']))
EOF
); then ok; echo "(h) $msg"; else bad "(h) $msg"; fi

# ---- (i) start = library ----
# A folder of four designs on the tiny mesh: rows 0 4, the target's own rows 0 2 4, a uniform
# network (no major edge: left out, the library has its own) and rows 0 8 (not on this mesh:
# left out). The library's three layouts come first in /trials (stage 2, full paths), the
# target's own layout is the best (objective ~0), and the search's start 0 begins there with
# the same full-path objective; with prestage_mix and prestage_from = uniform, start 0 is the
# prestage's answer from the uniform network and start 1 the library's best.
mkdir -p lib emptylib
printf '[design]\nfamily = fork\nspine = true\nrows = 0 4\n' >lib/a.ini
printf '[design]\nfamily = fork\nspine = true\nrows = 0 2 4\n' >lib/b.ini
printf '[design]\nfamily = uniform\n' >lib/c.ini
printf '[design]\nfamily = fork\nspine = true\nrows = 0 8\n' >lib/d.ini
printf '# not a design\n' >emptylib/README.txt
lib="--set search.start=library --set search.library=lib --set search.starts=2 --set search.max_evals=3"
if ! "$vm" design edges.ini -o lib.h5 -j 2 -q $lib 2>lib.err; then
    bad "(i) start = library: $(cat lib.err)"
elif ! "$vm" design edges.ini -o libmix.h5 -j 2 -q $lib --set search.prestage=metric \
        --set search.prestage_evals=6 --set search.prestage_mix=true \
        --set search.prestage_from=uniform 2>libmix.err; then
    bad "(i) start = library with the prestage: $(cat libmix.err)"
elif msg=$($py - <<'EOF' 2>&1
import h5py, numpy as np
d = h5py.File('lib.h5', 'r'); t = d['/trials']
st = t['stage'][:]; s = t['start'][:]; ev = t['eval'][:]; x = t['params'][:]; o = t['objective'][:]
assert np.array_equal(st[:3], [2, 2, 2]) and np.all(st[3:] == 0), st
assert np.array_equal(ev[:3], [0, 1, 2]) and np.all(t['verified'][:3] == 1)
assert np.all(x[0] == 0), 'the first library layout is not the uniform network'
assert d['/search'].attrs['start'] in (b'library', 'library')
name = d['/search'].attrs['start_layout']
assert name in (b'b', 'b'), 'start layout %r, want b (the target\'s own rows)' % name
assert int(np.argmin(o[:3])) == 2 and o[2] < 1e-6, o[:3]
lo, hi = d['/search/lower'][:], d['/search/upper'][:]
assert np.all((x[1] == lo) | (x[1] == hi)) and np.any(x[1] == hi), 'layout a is not a box corner'
r0 = np.flatnonzero((st == 0) & (s == 0) & (ev == 0))[0]
assert np.array_equal(x[r0], x[2]), 'start 0 is not the library best'
assert t['verified'][r0] == 1 and abs(o[r0] - o[2]) <= 1e-12 + 1e-9 * o[2], (o[r0], o[2])
m = h5py.File('libmix.h5', 'r'); mt = m['/trials']
mst = mt['stage'][:]; ms = mt['start'][:]; mev = mt['eval'][:]; mx = mt['params'][:]; mo = mt['objective'][:]
assert np.array_equal(mst[:3], [2, 2, 2]) and np.sum(mst == 1) == 6, mst[:12]
pre = np.flatnonzero(mst == 1)
assert np.array_equal(mo[:3], o[:3]), 'the library rows differ between the two runs'
b = pre[np.argmin(mo[pre])]
r0 = np.flatnonzero((mst == 0) & (ms == 0) & (mev == 0))[0]
r1 = np.flatnonzero((mst == 0) & (ms == 1) & (mev == 0))[0]
assert np.array_equal(mx[r0], mx[b]), 'start 0 is not the prestage best'
assert np.array_equal(mx[r1], x[2]), 'start 1 is not the library best'
assert m['/search'].attrs['prestage_from'] in (b'uniform', 'uniform')
print('library objectives %s, start at b; with the prestage from the uniform network, start 1 at b' % np.array2string(o[:3], precision=4))
EOF
); then ok; echo "(i) $msg"; else bad "(i) $msg"; fi

# --resume of a log cut inside the library stage (2 of its 3 rows) ends with the same trials.
if ! cp lib.h5 libcut.h5 || ! $py - <<'EOF' 2>libcut.err
import h5py
f = h5py.File('libcut.h5', 'r+')
for name, d in f['/trials'].items():
    d.resize(2, axis=0)
f.attrs['complete'] = 0
EOF
then
    bad "(i) cutting the log: $(cat libcut.err)"
elif ! "$vm" design edges.ini -o libcut.h5 -j 2 -q $lib --resume 2>libresume.err; then
    bad "(i) --resume of a log cut in the library stage: $(cat libresume.err)"
elif msg=$($py - <<'EOF' 2>&1
import h5py, numpy as np
d = h5py.File('lib.h5', 'r')['/trials']; c = h5py.File('libcut.h5', 'r')
assert int(c.attrs['complete']) == 1
ct = c['/trials']
# the library rows in order; the two starts' rows in the order their threads finished them
assert np.array_equal(ct['stage'][:3], d['stage'][:3]) and np.array_equal(ct['objective'][:3], d['objective'][:3])
rows = lambda t: sorted(zip(t['stage'][:], t['start'][:], t['eval'][:], t['objective'][:]))
assert rows(ct) == rows(d), 'resumed trials differ'
print('resumed through the library stage to the same %d trials' % len(d['eval']))
EOF
); then ok; echo "(i) $msg"; else bad "(i) $msg"; fi

# A best layout with no major edge (one segment of length 0) is the uniform network of the
# same cost; its design file must still read back (an empty explicit edge list does not).
printf '[scene]\nfile = tiny.ini\n[target]\nsource = file\nfile = target.h5\ntimes = 6\n[search]\nspace = segments\nsegments = 1\nstarts = 1\nmax_evals = 1\n[bounds]\nlength_1 = 0 0\n' >nomajor.ini
if "$vm" design nomajor.ini -o nomajor.h5 -q 2>nomajor.err && grep -q '^family = uniform$' nomajor_best.ini &&
    [ "$(complete_of nomajor.h5)" = 1 ]; then ok; else bad "(a) no major edge: $(cat nomajor.err)"; fi

# ---- (d) bad input ----
# expect_fail NAME NEEDLE design-args...: non-zero exit below 128, one stderr line holding
# NEEDLE, and no output file.
expect_fail() {
    local name=$1 needle=$2
    shift 2
    rm -f bad.h5
    "$vm" design "$@" -o bad.h5 -q >stdout.txt 2>stderr.txt
    local rc=$?
    if [ "$rc" -eq 0 ] || [ "$rc" -ge 128 ]; then
        bad "(d) $name: exit status $rc"
    elif [ "$(wc -l <stderr.txt)" -ne 1 ]; then
        bad "(d) $name: $(wc -l <stderr.txt) lines on stderr: $(cat stderr.txt)"
    elif ! grep -qF -- "$needle" stderr.txt; then
        bad "(d) $name: message lacks '$needle': $(cat stderr.txt)"
    elif [ -e bad.h5 ]; then
        bad "(d) $name: left bad.h5 behind"
    else
        ok
    fi
}
expect_fail "unknown algorithm" "GN_CRS2_LM" fam.ini --set search.algorithm=GN_NOSUCH
grep -q GN_NOSUCH stderr.txt || bad "(d) unknown algorithm: the name is not in the message"
printf '[scene]\nfile = tiny.ini\n[target]\nsource = file\nfile = target.h5\ntimes = 6\n[bounds]\nrow_spacing = 5 3\n' >empty.ini
expect_fail "empty bounds" "empty.ini:8: [bounds] row_spacing" empty.ini
expect_fail "empty bounds (--set)" "empty range" fam.ini --set "bounds.row_spacing=4 3"
printf '[scene]\nfile = tiny.ini\n[target]\nsource = file\nfile = target.h5\ntimes = 6\n[bounds]\nrow_spacing =\n' >nobounds.ini
expect_fail "bounds without numbers" "two numbers" nobounds.ini
printf '[mesh]\nmidline = 11\nhalf_rows = 3\n[flow]\nt_end = 10\n' >small.ini
printf '[scene]\nfile = small.ini\n[target]\nsource = file\nfile = target.h5\ntimes = 6\n' >wrongmesh.ini
expect_fail "target from a result on another mesh" "its mesh has 79 nodes, the scene's 65" wrongmesh.ini
$py -c "print(','.join(['0.01'] * 10))" >short.csv
printf '[scene]\nfile = tiny.ini\n[target]\nsource = csv\nfile = short.csv\ntimes = 6\n' >short.ini
expect_fail "csv target with 10 values" "10 values, but the mesh has 79 nodes" short.ini
$py -c "print(','.join(['0'] * 79))" >zero.csv
printf '[scene]\nfile = tiny.ini\n[target]\nsource = csv\nfile = zero.csv\ntimes = 6\n' >zero.ini
expect_fail "zero target" "zero on every interior node" zero.ini
expect_fail "gradient algorithm on the family space" "needs gradients" fam.ini --set search.algorithm=LD_MMA
expect_fail "start = scene on the family space" "start = scene needs space = edges" fam.ini --set search.start=scene
expect_fail "unknown start" "unknown start (allowed: uniform, scene, library)" edges.ini --set search.start=middle
expect_fail "start = library on the family space" "start = library needs space = edges" fam.ini --set search.start=library --set search.library=lib
expect_fail "start = library without a folder" "needs [search] library = DIR" edges.ini --set search.start=library
expect_fail "start = library, empty folder" "no design file with major edges in the folder" edges.ini --set search.start=library --set search.library=emptylib
expect_fail "start = library, no such folder" "cannot read the folder" edges.ini --set search.start=library --set search.library=nosuchdir
expect_fail "unknown prestage_from" "unknown prestage_from (allowed: start, uniform)" edges.ini --set search.prestage_from=middle
expect_fail "negative CPU budget" "expected a number >= 0" edges.ini --set search.max_cpu=-1
expect_fail "searched ratio in the edges space" "the ratio is not a parameter there" edges.ini --set "bounds.ratio=10 100"
expect_fail "edges bounds past the allowed range" "log_g" edges.ini --set "bounds.log_g=-30 3"
expect_fail "levels = two on the family space" "levels = two needs space = edges" fam.ini --set search.levels=two
expect_fail "unknown levels" "unknown levels (allowed: continuous, two)" edges.ini --set search.levels=three
expect_fail "prestage on the family space" "prestage = metric needs space = edges" fam.ini --set search.prestage=metric
expect_fail "unknown prestage" "unknown prestage (allowed: none, metric, scaled)" edges.ini --set search.prestage=curvature
expect_fail "no prestage evaluations" "prestage_evals" edges.ini --set search.prestage=scaled --set search.prestage_evals=0
expect_fail "prestage_mix not a boolean" "expected true or false" edges.ini --set search.prestage_mix=half
expect_fail "negative smoothing" "expected an integer 0 .. 10000" edges.ini --set search.prestage_smooth=-1
expect_fail "move limit past the box" "expected a number in [0, 1]" edges.ini --set search.move_limit=1.5
expect_fail "move limit without gradients" "move_limit = 0.1 is for the gradient algorithms" fam.ini --set search.move_limit=0.1

echo "cli_design: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
