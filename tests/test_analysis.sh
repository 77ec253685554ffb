#!/usr/bin/env bash
# End-to-end test of the figure scripts (analysis/): generate a synthetic run file and a
# small sweep file with the result layout, run every script on them, and check that each
# PNG exists and is not trivial (> 10 kB), that plot_correlation's own fit of the plotted
# points matches the stored /regression (and that a tampered fit is caught), that --help
# works, and that a bad case name fails with a message. Skips (exit 77) when
# /usr/bin/python3 lacks numpy, h5py or matplotlib. Given the veinmorph program, also
# writes the XDMF index of the synthetic files and reads it back independently
# (analysis/check_xdmf.py) against the HDF5 data.
#   tests/test_analysis.sh [SOURCE_DIR [VEINMORPH]]
set -u
src=${1:-${VM_SOURCE_DIR:-$(cd "$(dirname "$0")/.." && pwd)}}
veinmorph=${2:-}
py=/usr/bin/python3
an="$src/analysis"

if ! [ -x "$py" ] || ! "$py" -c 'import numpy, h5py, matplotlib' 2>/dev/null; then
    echo "skip: $py cannot import numpy, h5py and matplotlib"
    exit 77
fi

work=$(mktemp -d /tmp/vm_test_analysis_XXXXXX)
trap 'rm -rf "$work"' EXIT
passed=0
failed=0
ok() { passed=$((passed + 1)); }
bad() { failed=$((failed + 1)); echo "FAIL: $*" >&2; }

# Runs a command, which must succeed; output kept in $work/log.
run() {
    if "$@" >"$work/log" 2>&1; then ok; else bad "$* (exit $?)"; sed 's/^/  | /' "$work/log" >&2; fi
}

# PNG exists, starts with the PNG signature and is larger than 10 kB.
png() {
    local f=$1
    if [ ! -f "$f" ]; then bad "$f not written"; return; fi
    local size
    size=$(stat -c %s "$f")
    if [ "$(head -c 4 "$f" | od -An -c | tr -d ' ')" != "211PNG" ]; then
        bad "$f is not a PNG"
    elif [ "$size" -le 10240 ]; then
        bad "$f is only $size bytes"
    else
        ok
    fi
}

run "$py" "$an/make_synthetic_result.py" --t-end 30 "$work/run.h5"
run "$py" "$an/make_synthetic_result.py" "$work/sweep.h5" --sweep --t-end 30 \
    --cases uniform_a fork_c fork_e leaf_b loop_c

for s in plot_shapes plot_maps plot_correlation plot_regression plot_design animate plot_all \
         make_synthetic_result; do
    if "$py" "$an/$s.py" --help >"$work/help" 2>&1 && grep -qi "usage" "$work/help" &&
        [ "$(wc -l <"$work/help")" -ge 5 ]; then ok; else bad "$s.py --help"; fi
done

run "$py" "$an/plot_shapes.py" "$work/run.h5" "$work/shapes" --times 5 20
png "$work/shapes.png"
[ -s "$work/shapes.pdf" ] && ok || bad "shapes.pdf not written"
run "$py" "$an/plot_maps.py" "$work/sweep.h5" "$work/maps" --case loop_c --times 5 25
png "$work/maps.png"
run "$py" "$an/plot_regression.py" "$work/sweep.h5" "$work/reg_fork" --family fork
png "$work/reg_fork.png"
run "$py" "$an/plot_regression.py" "$work/sweep.h5" "$work/reg_all" --all-families
png "$work/reg_all.png"
run "$py" "$an/plot_regression.py" "$work/run.h5" "$work/sweep.h5" "$work/reg_files" --cases run fork_e
png "$work/reg_files.png"
run "$py" "$an/plot_design.py" "$work/sweep.h5" "$work/design_grid"
png "$work/design_grid.png"
run "$py" "$an/plot_design.py" "$work/run.h5" "$work/design_one"
png "$work/design_one.png"

# The correlation figure: the stored fit must equal the fit of the plotted points.
if "$py" "$an/plot_correlation.py" "$work/sweep.h5" "$work/corr" --case fork_c --time 20 \
    --strict >"$work/log" 2>&1 && grep -q "^fit t=20 .* match$" "$work/log" &&
    ! grep -q "warning" "$work/log"; then ok; else bad "plot_correlation on fork_c"; cat "$work/log" >&2; fi
png "$work/corr.png"
# ... and a file whose stored slope was altered must be caught (exit 3 with --strict).
cp "$work/sweep.h5" "$work/tampered.h5"
"$py" - "$work/tampered.h5" <<'EOF'
import sys, h5py
with h5py.File(sys.argv[1], "r+") as f:
    s = f["fork_c/regression/slope"]
    i = list(f["fork_c/regression/time"][...]).index(20.0)
    s[i] = s[i] * 1.01
EOF
"$py" "$an/plot_correlation.py" "$work/tampered.h5" "$work/corr_bad" --case fork_c --time 20 \
    --strict >"$work/log" 2>&1
rc=$?
if [ $rc -eq 3 ] && grep -q "MISMATCH" "$work/log" && grep -q "^warning: .*differs" "$work/log"; then
    ok
else
    bad "a tampered stored fit was not caught (exit $rc)"; cat "$work/log" >&2
fi

# A bad case name fails with a message naming the cases.
if ! "$py" "$an/plot_maps.py" "$work/sweep.h5" "$work/x" --case fork_z >"$work/log" 2>&1 &&
    grep -q "no case 'fork_z'; cases: uniform_a, fork_c" "$work/log"; then ok; else
    bad "unknown case not reported"; cat "$work/log" >&2; fi
# A sweep file without --case says so.
if ! "$py" "$an/plot_shapes.py" "$work/sweep.h5" "$work/x" >"$work/log" 2>&1 &&
    grep -q "sweep file" "$work/log"; then ok; else bad "sweep without --case"; cat "$work/log" >&2; fi

# The GIF needs Pillow: either a GIF with frames, or exit 2 with the reason.
"$py" "$an/animate.py" "$work/run.h5" "$work/anim" --every 5 >"$work/log" 2>&1
rc=$?
if "$py" -c 'import PIL' 2>/dev/null; then
    if [ $rc -eq 0 ] && [ "$(head -c 3 "$work/anim.gif")" = "GIF" ] &&
        "$py" -c "import sys; from PIL import Image; sys.exit(Image.open('$work/anim.gif').n_frames != 7)"; then
        ok
    else
        bad "animate.py (exit $rc)"; cat "$work/log" >&2
    fi
elif [ $rc -eq 2 ] && grep -q "python3-pil" "$work/log"; then ok; else bad "animate.py without Pillow"; fi

# Everything for a sweep into one folder (3 of its cases, PNG only, to stay quick):
# 1 design grid + 1 all-families regression + 1 per family + 3 per case.
run "$py" "$an/plot_all.py" "$work/sweep.h5" --out "$work/figures" --cases uniform_a fork_c loop_c \
    --times 5 20 --strict --png-only
n=$(ls "$work/figures"/*.png 2>/dev/null | wc -l)
want=$((1 + 1 + 3 + 3 * 3))
[ "$n" -eq "$want" ] && ok || bad "plot_all wrote $n PNGs, expected $want"
for f in "$work/figures"/*.png; do png "$f"; done

# The XDMF index, read back by an independent reader of the format.
if [ -n "$veinmorph" ] && [ -x "$veinmorph" ]; then
    run "$veinmorph" xdmf "$work/run.h5"
    run "$py" "$an/check_xdmf.py" "$work/run.xmf" "$work/run.h5"
    run "$veinmorph" xdmf "$work/run.h5" --form xdmf2 -o "$work/run2.xmf"
    run "$py" "$an/check_xdmf.py" "$work/run2.xmf" "$work/run.h5"
    run "$veinmorph" xdmf "$work/sweep.h5" --case leaf_b -o "$work/figures/leaf_b.xmf"
    run "$py" "$an/check_xdmf.py" "$work/figures/leaf_b.xmf" "$work/sweep.h5" --case leaf_b
    grep -q '>../sweep.h5:/leaf_b/shape/positions|' "$work/figures/leaf_b.xmf" && ok ||
        bad "leaf_b.xmf does not name ../sweep.h5 relative to itself"
fi

echo "analysis: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
