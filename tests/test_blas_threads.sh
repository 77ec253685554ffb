#!/usr/bin/env bash
# The BLAS thread settings of the user's environment must neither change results nor hang.
# The library runs CHOLMOD and the BLAS under it on one thread per call (src/model/serial.h);
# before that, with Debian's OpenBLAS openmp build and two OpenMP threads available outside a
# parallel region, a plain run spun for over 10 minutes without finishing an output time.
# Checked, each run under a timeout:
#   (a) the default scene to t = 3 gives the same positions and curvature, bit for bit, with
#       OMP_NUM_THREADS / OPENBLAS_NUM_THREADS unset, = 1 and = 2;
#   (b) a sweep of two scenes gives the same bits with -j 1 and -j 2 (threads unset and = 2),
#       in every case and in the /summary table, and its first case equals the lone run of
#       its scene.
#   tests/test_blas_threads.sh path/to/veinmorph SOURCE_DIR
set -u
vm=$(readlink -f "$1")
src=$(readlink -f "$2")
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
passed=0
failed=0
ok() { passed=$((passed + 1)); }
bad() { failed=$((failed + 1)); echo "FAIL: $*" >&2; }
limit=${VM_TEST_TIMEOUT:-240}
echo "BLAS: $("$vm" --version | sed -n 's/^BLAS: //p')"

# run_env OUT ENV...: veinmorph run of the default scene to t = 3 under env ENV.
run_env() {
    local out=$1
    shift
    env -u OMP_NUM_THREADS -u OPENBLAS_NUM_THREADS "$@" timeout -k 10 "$limit" "$vm" run \
        "$src/experiments/default.ini" -q -o "$out" --set flow.t_end=3 \
        --set analysis.tau_fit=false 2>err.txt
    local rc=$?
    { [ $rc -eq 124 ] || [ $rc -eq 137 ]; } && echo "timed out after $limit s" >>err.txt
    return $rc
}

# same A B [GROUP_A [GROUP_B]]: positions and K of two result files (in groups) identical.
same() {
    /usr/bin/python3 - "$@" <<'PY'
import sys, h5py, numpy as np
a, b = sys.argv[1], sys.argv[2]
ga = sys.argv[3] if len(sys.argv) > 3 else ""
gb = sys.argv[4] if len(sys.argv) > 4 else ga
with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
    for d in ("shape/positions", "shape/gaussian_curvature", "shape/energy"):
        x, y = fa[ga + "/" + d][...], fb[gb + "/" + d][...]
        if x.shape != y.shape or not np.array_equal(x.view(np.uint64), y.view(np.uint64)):
            diff = np.max(np.abs(x - y)) if x.shape == y.shape else "shape"
            print(f"{d} differs: {a}{ga} vs {b}{gb}: max |diff| {diff}")
            sys.exit(1)
PY
}

# (a) one run, three thread settings.
if run_env unset.h5; then ok; else bad "run with the thread variables unset: $(cat err.txt)"; fi
if run_env one.h5 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1; then ok; else
    bad "run with 1 thread: $(cat err.txt)"
fi
if run_env two.h5 OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2; then ok; else
    bad "run with 2 threads: $(cat err.txt)"
fi
if [ -f unset.h5 ] && [ -f one.h5 ] && [ -f two.h5 ]; then
    if same one.h5 unset.h5 && same one.h5 two.h5; then ok; else
        bad "results depend on OMP_NUM_THREADS / OPENBLAS_NUM_THREADS"
    fi
fi

# (b) a sweep of two scenes on one and two threads.
printf '[sweep]\nscenes = %s/experiments/default.ini %s/experiments/fork_b.ini\n' "$src" "$src" \
    >sweep.ini
sweep() {
    local out=$1 j=$2
    shift 2
    env -u OMP_NUM_THREADS -u OPENBLAS_NUM_THREADS "$@" timeout -k 10 "$limit" "$vm" sweep sweep.ini \
        -q -j "$j" -o "$out" --set flow.t_end=3 --set analysis.tau_fit=false 2>err.txt
}
if sweep j1.h5 1; then ok; else bad "sweep -j 1: $(cat err.txt)"; fi
if sweep j2.h5 2; then ok; else bad "sweep -j 2: $(cat err.txt)"; fi
if sweep j2t.h5 2 OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2; then ok; else
    bad "sweep -j 2 with 2 BLAS threads: $(cat err.txt)"
fi
if [ -f j1.h5 ] && [ -f j2.h5 ] && [ -f j2t.h5 ]; then
    # The sweep's case groups that hold shapes.
    cases=$(/usr/bin/python3 - j1.h5 <<'PY'
import sys, h5py
f = h5py.File(sys.argv[1], "r")
print(" ".join(k for k in f if isinstance(f[k], h5py.Group) and "shape" in f[k]))
PY
)
    n=0
    for c in $cases; do
        n=$((n + 1))
        if same j1.h5 j2.h5 "/$c" && same j1.h5 j2t.h5 "/$c"; then ok; else
            bad "sweep case $c differs between -j 1 and -j 2"
        fi
    done
    [ "$n" -eq 2 ] && ok || bad "expected 2 sweep cases with shapes, found '$cases'"
    # The summary table too (every column but the wall time).
    if /usr/bin/python3 - j1.h5 j2.h5 j2t.h5 <<'PY'; then ok; else bad "sweep /summary differs"; fi
import sys, h5py, numpy as np
ref = h5py.File(sys.argv[1], "r")["summary"]
for other in sys.argv[2:]:
    s = h5py.File(other, "r")["summary"]
    for k in ref:
        a, b = ref[k][...], s[k][...]
        if k == "wall_time" or a.dtype.kind != "f":
            continue
        if not np.array_equal(a.view(np.uint64), b.view(np.uint64)):
            print(f"/summary/{k} differs: {sys.argv[1]} vs {other}")
            sys.exit(1)
PY
    first=${cases%% *}
    if [ -f one.h5 ] && [ -n "$first" ]; then
        if same one.h5 j2.h5 "" "/$first"; then ok; else
            bad "sweep case $first differs from the lone run of its scene"
        fi
    fi
fi

echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
