#!/bin/bash
# A veinmorph sweep on a Slurm cluster: one MPI rank per node, THREADS cases at once inside
# each rank (OpenMP), rank 0 writing the one result file. Submit from the directory that
# holds the sweep file:
#   sbatch experiments/slurm_sweep.sh SWEEP.ini OUT.h5
# and, after a time-out, a crash or scancel, the same command with RESUME=1 in the
# environment continues it (finished cases are kept):
#   RESUME=1 sbatch experiments/slurm_sweep.sh SWEEP.ini OUT.h5
#
# Ranks and threads: each case is single-threaded (CHOLMOD's BLAS runs one thread per call),
# so a node runs as many cases at once as it has cores: --cpus-per-task = the node's cores,
# and -j takes it from SLURM_CPUS_PER_TASK. Rank 0 also runs cases beside handing them
# out; its coordinating thread sleeps between messages.
#
# The file: only rank 0 opens it, so it must be on a file system rank 0's node can write
# (the submission directory, or $SCRATCH), not a node-local /tmp; nothing needs parallel
# HDF5 or a shared lock. It is flushed after every finished case.
#SBATCH --job-name=veinmorph-sweep
#SBATCH --nodes=4
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=32
#SBATCH --time=04:00:00
#SBATCH --output=veinmorph-sweep-%j.log
set -eu
sweep=${1:?usage: sbatch slurm_sweep.sh SWEEP.ini OUT.h5}
out=${2:?usage: sbatch slurm_sweep.sh SWEEP.ini OUT.h5}
threads=${SLURM_CPUS_PER_TASK:-1}
resume=()
if [ "${RESUME:-0}" = 1 ]; then resume=(--resume); fi
# OpenMP threads stay on the task's cores; BLAS inside a case stays serial.
export OMP_PROC_BIND=false OMP_NUM_THREADS="$threads"
# srun starts one rank per task (Slurm's PMIx); `mpirun` works as well inside the
# allocation. A signal to the job (scancel, the time limit) reaches every rank: running
# cases stop after their current output time and the file is closed with complete = 0.
srun --cpu-bind=none veinmorph sweep "$sweep" -o "$out" -j "$threads" "${resume[@]}"
