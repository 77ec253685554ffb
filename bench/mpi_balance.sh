#!/usr/bin/env bash
# Load balance of `mpirun -n N veinmorph sweep`: a 64-case sweep (13 x 6 fork sheets, t_end
# 10..80, four ratios, four seeds: cases differ about ten-fold in cost) on N = 1, 2, 4, 8
# ranks of one thread each (oversubscribed on a small machine), each reporting from its own
# file busy / (wall x ranks): the sum of the cases' wall times (/summary/wall_time) over the
# sweep's wall time (root wall_total) times the ranks. 1 means no rank ever waited.
#   bench/mpi_balance.sh path/to/veinmorph [RANKS ...]   (default ranks: 1 2 4 8)
set -eu
vm=$(readlink -f "$1")
shift
ranks=${*:-1 2 4 8}
export OMPI_ALLOW_RUN_AS_ROOT=${OMPI_ALLOW_RUN_AS_ROOT:-1}
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=${OMPI_ALLOW_RUN_AS_ROOT_CONFIRM:-1}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
printf '[mesh]\nmidline = 13\nhalf_rows = 6\n[design]\nfamily = fork\nrows = 0 4\n[flow]\nt_end = 10\n' >b.ini
printf '[sweep]\nbase = b.ini\n[vary]\nflow.t_end = 10 20 40 80\ndesign.ratio = 10 100 1000 3000\nmechanics.seed = 1 2 3 4\n' >bal.ini
echo "# $(date -u +%FT%TZ), $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# ranks  cases  busy_s  wall_s  busy/(wall*ranks)  shortest_case_s  longest_case_s"
for n in $ranks; do
    mpirun --oversubscribe -n "$n" "$vm" sweep bal.ini -o "bal$n.h5" -j 1 -q
    /usr/bin/python3 - "bal$n.h5" "$n" <<'EOT'
import sys, h5py
f = h5py.File(sys.argv[1], 'r')
n = int(sys.argv[2])
w = f['summary/wall_time'][()]
wall = float(f.attrs['wall_total'])
assert int(f.attrs['complete']) == 1 and len(w) == 64
print('%7d  %5d  %6.1f  %6.1f  %17.3f  %15.2f  %14.2f' % (n, len(w), w.sum(), wall,
      w.sum() / (wall * n), w.min(), w.max()))
EOT
done
