#!/usr/bin/env bash
# `mpirun -n N veinmorph sweep` against a single-process `-j 1` sweep of the same cases
# (13 x 6 and 11 x 5 sheets, flow and shapes to t = 20..400):
#   (a) N = 1, 2, 3 ranks with -j 1, 2 ranks with -j 2, and 2 ranks with rank 0 only
#       coordinating: every dataset and attribute of every case and of /summary equals the
#       single-process file's bit for bit, wall times and provenance excepted; a contact
#       sweep (fork_c, fork_b to t = 8) on 2 ranks too, with the barrier's series in the file;
#   (b) a case that fails at run time (on_failure = stop, max_iter = 1) is marked failed with
#       the single-process status and message, the other cases finish: exit 1;
#   (c) SIGINT to mpirun mid-sweep: every rank stops, the file is valid with complete = 0
#       (and when /summary made it in Open MPI's 1 s window, a case is interrupted), and
#       `mpirun ... --resume` completes it bit-identical to the uninterrupted sweep;
#   (d) SIGKILL to one worker rank: mpirun ends (no hang, within 60 s), the file is valid
#       with complete = 0 (odls_base_sigkill_timeout 10 s), and --resume completes it as
#       in (c).
#   tests/test_mpi_sweep.sh path/to/veinmorph MPI_BUILT(yes|no)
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
# CI runs as root, which Open MPI refuses unless told.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# In the sanitizer build (tests/run.sh sets VM_SANITIZED), leaks are not checked here: Open
# MPI's runtime leaks in components it unloads at MPI_Finalize, frames LeakSanitizer cannot
# name or suppress. Every other sanitizer check stands; the code a rank runs is, but for
# src/cli/mpi.c, the single-process sweep's and search's, leak-checked by their own tests.
if [ "${VM_SANITIZED:-0}" = 1 ]; then
    export ASAN_OPTIONS="${ASAN_OPTIONS:-}:detect_leaks=0"
fi
mpi() { mpirun --oversubscribe -n "$@"; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
passed=0
failed=0
ok() { passed=$((passed + 1)); }
bad() { failed=$((failed + 1)); echo "FAIL: $*" >&2; }

cat >base.ini <<'EOT'
[mesh]
midline = 11
half_rows = 5
[design]
family = fork
rows = 0 3
[flow]
t_end = 20
[analysis]
regression_t_min = 1
regression_t_max = 20
EOT
printf '[sweep]\nbase = base.ini\n[vary]\ndesign.ratio = 10 1000 3000\nmechanics.seed = 1 2\n' >sw.ini
sed 's/t_end = 20/t_end = 400/; s/regression_t_max = 20/regression_t_max = 400/; s/midline = 11/midline = 13/; s/half_rows = 5/half_rows = 6/' \
    base.ini >long.ini
printf '[sweep]\nbase = long.ini\n[vary]\ndesign.ratio = 10 100 1000 3000\nmechanics.seed = 1 2\n' >long_sw.ini
printf '[mechanics]\non_failure = stop\n' | cat base.ini - >stop.ini
printf '[sweep]\nbase = stop.ini\n[vary]\nmechanics.max_iter = 200 1\ndesign.ratio = 10 1000\n' >fail_sw.ini

# same.py A B: every dataset and attribute of A equals B's (bytes; NaN equals NaN), wall times
# and the provenance of the invocation excepted (the shared tests/h5_same.py).
here=$(dirname "$(readlink -f "$0")")
cp "$here/h5_same.py" same.py
# state FILE: "complete status..." of a sweep file, or "unreadable"
state() {
    $py -c 'import sys, h5py; f = h5py.File(sys.argv[1], "r"); print(int(f.attrs["complete"]), *f["summary/status"][()])' "$1" 2>/dev/null ||
        echo unreadable
}

# (a) identical results
if ! "$vm" sweep sw.ini -o ref.h5 -j 1 -q 2>ref.err; then
    bad "single-process sweep: $(cat ref.err)"
    echo "passed $passed, failed $failed"
    exit 1
fi
for run in "1 -j 1" "2 -j 1" "3 -j 1" "2 -j 2"; do
    set -- $run
    out=n$1_j$3.h5
    if mpi "$1" "$vm" sweep sw.ini -o "$out" "$2" "$3" -q >"$out.log" 2>&1 &&
        $py same.py ref.h5 "$out" >/dev/null 2>"$out.cmp"; then ok; else
        bad "(a) mpirun -n $1 -j $3: $(tail -3 "$out.log") $(tail -2 "$out.cmp")"; fi
done
if VEINMORPH_MPI_RANK0=coordinate mpi 2 -x VEINMORPH_MPI_RANK0 "$vm" sweep sw.ini -o coord.h5 -q \
        >coord.log 2>&1 && $py same.py ref.h5 coord.h5 >/dev/null 2>coord.cmp; then ok; else
    bad "(a) rank 0 coordinating only: $(tail -3 coord.log) $(tail -2 coord.cmp)"; fi
# contact runs: rank 0 writes the barrier's series and attributes the workers' shapes carry
# (fork_c comes within the gap from t = 6), bit-identical to one process
exp=$here/../experiments
printf '[sweep]\nscenes = %s/fork_c.ini %s/fork_b.ini\n' "$exp" "$exp" >contact_sw.ini
cset="--set flow.t_end=8 --set mechanics.contact=barrier"
if "$vm" sweep contact_sw.ini -o cref.h5 -j 1 -q $cset 2>cref.err &&
    mpi 2 "$vm" sweep contact_sw.ini -o cmpi.h5 -j 1 -q $cset >cmpi.log 2>&1 &&
    $py same.py cref.h5 cmpi.h5 >/dev/null 2>cmpi.cmp &&
    $py -c 'import sys, h5py; f = h5py.File(sys.argv[1], "r"); assert f["fork_c/shape/contact_pairs"][()].max() > 0 and f["fork_c"].attrs["contact_times"] > 0' cmpi.h5 2>>cmpi.cmp; then ok; else
    bad "(a) contact sweep on 2 ranks: $(tail -3 cref.err cmpi.log) $(tail -2 cmpi.cmp)"; fi
# the progress line names the ranks
if mpi 2 "$vm" sweep sw.ini -o lines.h5 2>&1 | grep -q "6 cases on 2 ranks x 1 thread"; then ok; else
    bad "(a) no 'on 2 ranks' line"; fi

# (b) a case failing on a rank: the same failure as in one process, the others finish
"$vm" sweep fail_sw.ini -o fref.h5 -j 1 -q 2>/dev/null
rc_ref=$?
mpi 3 "$vm" sweep fail_sw.ini -o fmpi.h5 -q >fmpi.log 2>&1
rc=$?
st=$(state fmpi.h5)
if [ $rc_ref -eq 1 ] && [ $rc -ne 0 ] && [ "$st" = "0 0 0 1 1" ] &&
    $py same.py fref.h5 fmpi.h5 >/dev/null 2>fmpi.cmp; then ok; else
    bad "(b) failing case: rc $rc_ref/$rc, state '$st' (want '0 0 0 1 1'): $(tail -2 fmpi.cmp)"; fi

"$vm" sweep long_sw.ini -o long_ref.h5 -j 2 -q 2>/dev/null || bad "long single-process sweep"

# start_long OUT TIMEOUT: a 3-rank sweep of long_sw.ini in the background (pid in $pid),
# returned once two cases are reported finished. On a signal, or when a rank dies, mpirun
# sends the ranks SIGTERM after odls_base_sigkill_timeout seconds (default 1) and SIGKILL as
# many seconds later: TIMEOUT here, so that rank 0 always has the time to finish its output
# time in progress and write /summary on a loaded machine.
# (mpirun exec'd from Python with SIGINT at its default: a script's background job starts
# with SIGINT ignored, and mpirun would keep it so)
start_long() {
    rm -f "$1"
    OMPI_MCA_odls_base_sigkill_timeout=$2 \
        $py -c 'import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); os.execvp(sys.argv[1], sys.argv[1:])' \
        mpirun --oversubscribe -n 3 "$vm" sweep long_sw.ini -o "$1" >"$1.err" 2>&1 &
    pid=$!
    for _ in $(seq 1 1200); do
        [ "$(grep -c '^\[[0-9]*/8\] .*converged' "$1.err" 2>/dev/null)" -ge 2 ] && break
        kill -0 $pid 2>/dev/null || break
        sleep 0.05
    done
}
# resumed OUT WHAT: --resume completes OUT bit-identical to the uninterrupted sweep
resumed() {
    if mpi 2 "$vm" sweep long_sw.ini -o "$1" -q --resume >"$1.resume" 2>&1 &&
        [ "$(state "$1")" = "1 0 0 0 0 0 0 0 0" ] &&
        $py same.py long_ref.h5 "$1" >/dev/null 2>"$1.cmp"; then ok; else
        bad "$2 --resume: $(tail -3 "$1.resume") $(tail -2 "$1.cmp")"; fi
}

# (c) SIGINT to mpirun, at the default timeout: a 1 s window from SIGTERM to SIGKILL, in
# which rank 0 writes /summary when it finishes in time; the file is valid with
# complete = 0 either way
start_long int.h5 1
kill -INT $pid
wait $pid
st=$(state int.h5)
complete=$($py -c 'import sys, h5py; print(int(h5py.File(sys.argv[1], "r").attrs["complete"]))' int.h5 2>/dev/null)
if [ "$complete" = 0 ]; then ok; else bad "(c) after SIGINT: complete '$complete': $(tail -5 int.h5.err)"; fi
case $st in
unreadable | *-8*) ok ;;
*) bad "(c) /summary but no case interrupted: '$st'" ;;
esac
resumed int.h5 "(c)"

# (d) SIGKILL to a worker rank (rank 2, found by its environment)
start_long kill.h5 10
victim=
for p in $(pgrep -f "long_sw.ini -o kill.h5"); do
    if tr '\0' '\n' <"/proc/$p/environ" 2>/dev/null | grep -qx 'OMPI_COMM_WORLD_RANK=2'; then
        victim=$p
    fi
done
if [ -z "$victim" ]; then
    bad "(d) no rank 2 process under mpirun $pid"
    kill $pid
else
    kill -9 "$victim"
    for _ in $(seq 1 600); do
        kill -0 $pid 2>/dev/null || break
        sleep 0.1
    done
    if kill -0 $pid 2>/dev/null; then
        bad "(d) mpirun still running 60 s after a worker was killed"
        kill -9 $pid
    else ok; fi
fi
wait $pid
# valid, complete = 0; /summary only when rank 0 finished before mpirun's SIGKILL (seen
# both ways on this loaded machine, even at 10 s)
complete=$($py -c 'import sys, h5py; print(int(h5py.File(sys.argv[1], "r").attrs["complete"]))' kill.h5 2>/dev/null)
if [ "$complete" = 0 ]; then ok; else
    bad "(d) after killing a worker: complete '$complete': $(tail -5 kill.h5.err)"; fi
resumed kill.h5 "(d)"

echo "passed $passed, failed $failed"
[ "$failed" -eq 0 ]
