#!/usr/bin/env bash
# The paper sweep (experiments/paper.ini, 16 cases) on this machine two ways, alternating:
# one process with -j 2, and `mpirun -n 2 ... -j 1` (two ranks of one thread, rank 0 also
# coordinating), REPEATS times each (default 2). Prints the wall time of each (the file's
# root wall_total and the command's own elapsed time) and the CPU time of the command, and
# checks that every MPI file equals the -j 2 file (datasets and attributes, wall times and
# provenance excepted).
#   bench/mpi_paper.sh path/to/veinmorph SOURCE_ROOT [REPEATS]
set -eu
vm=$(readlink -f "$1")
root=$(readlink -f "$2")
reps=${3:-2}
export OMPI_ALLOW_RUN_AS_ROOT=${OMPI_ALLOW_RUN_AS_ROOT:-1}
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=${OMPI_ALLOW_RUN_AS_ROOT_CONFIRM:-1}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
wall() { /usr/bin/python3 -c 'import sys, h5py; print("%.1f" % h5py.File(sys.argv[1], "r").attrs["wall_total"])' "$1"; }
echo "# $(date -u +%FT%TZ), $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# how                   file_wall_s  elapsed_s  cpu_s (user+sys, all processes)"
for r in $(seq 1 "$reps"); do
    /usr/bin/time -f '%e %U %S' -o t1 "$vm" sweep "$root/experiments/paper.ini" -o j2.h5 -j 2 -q
    read -r e u s <t1
    printf '%-24s %11s  %9s  %5.1f\n' "-j 2" "$(wall j2.h5)" "$e" "$(echo "$u + $s" | bc)"
    /usr/bin/time -f '%e %U %S' -o t2 mpirun --oversubscribe -n 2 "$vm" sweep \
        "$root/experiments/paper.ini" -o n2.h5 -j 1 -q
    read -r e u s <t2
    printf '%-24s %11s  %9s  %5.1f\n' "mpirun -n 2 -j 1" "$(wall n2.h5)" "$e" "$(echo "$u + $s" | bc)"
    /usr/bin/python3 "$root/tests/h5_same.py" j2.h5 n2.h5
done
