#!/usr/bin/env bash
# `mpirun -n N veinmorph design` against a single-process `-j 1` search with the same seed
# (5 starts of GN_CRS2_LM over the fork family on an 11 x 4 sheet, 12 evaluations each):
#   (a) N = 1, 2, 3 with -j 1 and N = 2 with -j 2: the trial log holds the same rows (in the
#       order they finished; sorted by start and evaluation, every column equal bit for bit
#       but wall times and cache hits), /best, /forward and every other dataset and attribute
#       equal (wall and CPU times, cache counts and provenance aside), and the best layout's design
#       file is the same file;
#   (b) --resume with more than one rank is refused (exit 2);
#   (c) an edges search with restarts (LD_MMA from the uniform network, which stalls on the
#       flat plateau and restarts) on 3 ranks with rank 0 only coordinating
#       (VEINMORPH_MPI_RANK0=coordinate), so every start runs on a worker: /best the same,
#       n_restarts included and > 0, so the workers' restarts are counted;
#   (d) max_cpu is the job's: on 2 ranks with a budget of 3 CPU seconds the ranks' own CPU
#       times (bash's `times` around each) add up to about 3 s, not to 3 s each, /best
#       records the job's CPU (>= the budget) and the search is marked stopped.
#   tests/test_mpi_design.sh path/to/veinmorph MPI_BUILT(yes|no)
# Skipped (exit 77) when veinmorph was built without MPI or mpirun / h5py are missing.
set -u
vm=$(readlink -f "$1")
py=/usr/bin/python3
if [ "${2:-no}" != yes ]; then
    echo "skipping: veinmorph built without MPI (-Dmpi)"
    exit 77
fi
if ! command -v mpirun >/dev/null || ! $py -c 'import h5py, numpy' 2>/dev/null; then
    echo "skipping: no mpirun, or /usr/bin/python3 lacks h5py or numpy"
    exit 77
fi
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# In the sanitizer build (tests/run.sh sets VM_SANITIZED), leaks are not checked here: Open
# MPI's runtime leaks in components it unloads at MPI_Finalize, frames LeakSanitizer cannot
# name or suppress. Every other sanitizer check stands; the code a rank runs is, but for
# src/cli/mpi.c, the single-process sweep's and search's, leak-checked by their own tests.
if [ "${VM_SANITIZED:-0}" = 1 ]; then
    export ASAN_OPTIONS="${ASAN_OPTIONS:-}:detect_leaks=0"
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
passed=0
failed=0
ok() { passed=$((passed + 1)); }
bad() { failed=$((failed + 1)); echo "FAIL: $*" >&2; }

cat >tiny.ini <<'EOT'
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
EOT
cat >fam.ini <<'EOT'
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
starts = 5
max_evals = 12
seed = 2
[bounds]
row_spacing = 3 5
[output]
forward = true
EOT
cat >same.py <<'EOT'
import sys, h5py, numpy as np
a, b = h5py.File(sys.argv[1], 'r'), h5py.File(sys.argv[2], 'r')
def rows(f):
    t = f['trials']
    order = np.lexsort((t['eval'][()], t['start'][()]))
    return {k: t[k][()][order] for k in t if k not in ('wall', 'elapsed', 'cached')}
ra, rb = rows(a), rows(b)
assert sorted(ra) == sorted(rb), 'trial columns differ'
for k in ra:
    assert ra[k].shape == rb[k].shape and ra[k].tobytes() == rb[k].tobytes(), 'trials/%s differs' % k
assert len(ra['eval']) == 60, '%d trials, not 5 starts x 12' % len(ra['eval'])
assert len(np.unique(ra['objective'])) > 3, 'a search whose objective hardly varies'
skip = ('wall', 'cpu', 'created', 'host', 'command_line', 'git_commit', 'n_cache_hits', 'n_forward',
        'evals_per_second')
names, other = [], []
a.visit(names.append)
b.visit(other.append)
assert sorted(names) == sorted(other), 'objects differ'
for name in names + ['/']:
    if name.startswith('trials'):
        continue
    oa, ob = a[name], b[name]
    if isinstance(oa, h5py.Dataset):
        assert oa[()].tobytes() == ob[()].tobytes(), 'dataset %s differs' % name
    assert sorted(oa.attrs) == sorted(ob.attrs), '%s: attributes differ' % name
    for k in oa.attrs:
        if not k.startswith(skip):
            assert np.asarray(oa.attrs[k]).tobytes() == np.asarray(ob.attrs[k]).tobytes(), \
                '%s: attribute %s differs' % (name, k)
print('equal; best', list(a['best/params'][()]))
EOT
if ! "$vm" run tiny.ini -o target.h5 -q 2>run.err; then
    bad "veinmorph run tiny.ini: $(cat run.err)"
    echo "passed $passed, failed $failed"
    exit 1
fi
# Each search in its own directory with the same output name: the file names it writes
# (the best layout's design file) are then the same.
mkdir ref
if ! (cd ref && "$vm" design ../fam.ini -o d.h5 -j 1 -q) 2>ref.err; then
    bad "single-process design: $(cat ref.err)"
    echo "passed $passed, failed $failed"
    exit 1
fi
for run in "1 1" "2 1" "3 1" "2 2"; do
    set -- $run
    d=n$1_j$2
    mkdir "$d"
    if (cd "$d" && mpirun --oversubscribe -n "$1" "$vm" design ../fam.ini -o d.h5 -j "$2" -q) \
            >"$d.log" 2>&1 && $py same.py ref/d.h5 "$d/d.h5" >/dev/null 2>"$d.cmp" &&
        cmp -s ref/d_best.ini "$d/d_best.ini"; then ok; else
        bad "(a) mpirun -n $1 -j $2: $(tail -3 "$d.log") $(tail -2 "$d.cmp")"; fi
done

# (b) no --resume across ranks (yet)
mpirun --oversubscribe -n 2 "$vm" design fam.ini -o ref/d.h5 --resume -q >resume.log 2>&1
rc=$?
if [ $rc -ne 0 ] && grep -q -- "--resume runs on one rank" resume.log; then ok; else
    bad "(b) --resume over 2 ranks: rc $rc: $(tail -2 resume.log)"; fi

# (c) the restarts of every rank are counted
cat >edges.ini <<'EOT'
[scene]
file = tiny.ini
[target]
source = file
file = target.h5
times = 6
[search]
space = edges
algorithm = LD_MMA
starts = 4
max_evals = 25
seed = 2
restart = true
continuation = true
[output]
forward = false
EOT
mkdir eref en2
if (cd eref && "$vm" design ../edges.ini -o d.h5 -j 1 -q) >eref.log 2>&1 &&
    (cd en2 && VEINMORPH_MPI_RANK0=coordinate mpirun --oversubscribe -n 3 \
        -x VEINMORPH_MPI_RANK0 "$vm" design ../edges.ini -o d.h5 -j 1 -q) \
        >en2.log 2>&1 &&
    $py - eref/d.h5 en2/d.h5 >edges.cmp 2>&1 <<'EOT'
import sys, h5py, numpy as np
a, b = h5py.File(sys.argv[1], 'r')['best'], h5py.File(sys.argv[2], 'r')['best']
assert a.attrs['n_restarts'] > 0, 'no restart in the reference search'
for k in ('n_restarts', 'n_evals', 'n_failed', 'objective', 'start'):
    assert a.attrs[k] == b.attrs[k], '%s: %r against %r' % (k, a.attrs[k], b.attrs[k])
assert a['params'][()].tobytes() == b['params'][()].tobytes(), 'best params differ'
print('restarts', a.attrs['n_restarts'])
EOT
then ok; else bad "(c) edges restarts on 3 ranks: $(tail -2 en2.log) $(tail -3 edges.cmp)"; fi

# (d) one CPU budget for every rank: (a)'s search with a budget of 3 CPU seconds in place of
# its evaluation count, and no forward run after it
sed -e 's/^max_evals = 12$/max_evals = 1000000\nmax_cpu = 3/' -e 's/^forward = true$/forward = false/' \
    fam.ini >budget.ini
mkdir bud
# A search stopped by its budget exits 1 on rank 0; mpirun would then kill the other
# rank's shell before its `times` (seen in CI), unless told to let every rank end.
(cd bud && mpirun --oversubscribe --mca orte_abort_on_non_zero_status 0 -n 2 bash -c \
    '"$0" design ../budget.ini -o d.h5 -j 1 -q; rc=$?; times >"cpu.$OMPI_COMM_WORLD_RANK"; exit $rc' \
    "$vm") >bud.log 2>&1
if $py - bud >bud.cmp 2>&1 <<'EOT'
import sys, re, h5py
d = sys.argv[1]
def cpu(path):
    # `times`: the shell's user and system time, then its children's (the rank)
    kids = open(path).read().split('\n')[1]
    return sum(60 * float(m) + float(s) for m, s in re.findall(r'(\d+)m([\d.]+)s', kids))
ranks = [cpu('%s/cpu.%d' % (d, r)) for r in (0, 1)]
best = h5py.File(d + '/d.h5', 'r')['best']
assert best.attrs['stopped'] == 1, 'the search was not stopped by its budget'
assert best.attrs['cpu'] >= 3, '/best cpu %.2f s is below the budget' % best.attrs['cpu']
assert min(ranks) > 0.5, 'a rank did no work: %s' % ranks
assert sum(ranks) < 4.5, 'the ranks used %.2f s of CPU in all (%s) for a 3 s budget' % (
    sum(ranks), ' + '.join('%.2f' % c for c in ranks))
print('ranks', ranks, 'recorded', best.attrs['cpu'])
EOT
then ok; else bad "(d) max_cpu over 2 ranks: $(tail -2 bud.log) $(tail -3 bud.cmp)"; fi

echo "passed $passed, failed $failed"
[ "$failed" -eq 0 ]
