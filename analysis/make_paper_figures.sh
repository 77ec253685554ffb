#!/usr/bin/env bash
# Regenerates every figure of REPRODUCTION.md from scratch: the paper's sweep (16 runs),
# the sweep of the two choices of docs/model.md, then every plot into results/figures/.
# Usage: bash analysis/make_paper_figures.sh [BUILD_DIR] [THREADS]   (from the repository root)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
threads=${2:-2}
out=${VM_RESULTS:-results}
mkdir -p "$out/figures"
[ -x "$build/veinmorph" ] || { echo "no $build/veinmorph: run 'meson setup $build && ninja -C $build' first" >&2; exit 2; }
"$build/veinmorph" sweep experiments/paper.ini -j "$threads" -o "$out/paper.h5"
# The paper's literal start (zero_pressure) is refused at t = 0 (negative rest length at
# the source, see REPRODUCTION.md), so this sweep ends with 4 failed cases by design.
"$build/veinmorph" sweep experiments/choices.ini -j "$threads" -o "$out/choices.h5" || true
"$build/veinmorph" sweep experiments/choices.ini -j "$threads" -o "$out/choices_flow.h5" \
    --set mechanics.enabled=false
/usr/bin/python3 analysis/plot_all.py "$out/paper.h5" --out "$out/figures" --png-only \
    --times 5 10 18 25 50 --dpi 100
echo "figures in $out/figures/"
