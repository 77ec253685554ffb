#!/usr/bin/env bash
# End-to-end test of the figure scripts (analysis/): generate a synthetic run file and a
# small sweep file with the result layout, run every script on them, and check that each
# PNG exists and is not trivial (> 10 kB), that plot_correlation's own fit of the plotted
# points matches the stored /regression (and that a tampered fit is caught), that --help
# works, and that a bad case name fails with a message. The scientist's options: shapes
# coloured by K (diverging, symmetric), the scale bar in rho0, per-time K limits (against
# percentiles computed here), a flow-only file's w maps, text of at least 1/80 of the
# figure's width, and bad options refused in one line. Skips (exit 77) when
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
# A shape that passes through itself: the warning names the stored and recounted
# crossings (134 = 4 (M - j - 1) - 2 for the fold of make_synthetic_result.py, M = 37,
# j = 2), and red markers appear on the panels (below the titles, which may be red too);
# the unfolded figure above has none.
run "$py" "$an/make_synthetic_result.py" --t-end 30 "$work/fold.h5" --fold-through 20
if "$py" "$an/plot_shapes.py" "$work/fold.h5" "$work/fold" --times 5 20 >"$work/log" 2>&1 &&
    grep -q "^warning: t = 20: the sheet passes through itself (134 crossings stored, 134 found); [1-9][0-9]* triangles marked red" "$work/log" &&
    ! grep -q "t = 5:" "$work/log"; then ok; else bad "plot_shapes on a self-intersecting shape"; cat "$work/log" >&2; fi
png "$work/fold.png"
red_pixels() {
    "$py" - "$1" <<'EOF2'
import sys
import matplotlib.image as mpimg
im = mpimg.imread(sys.argv[1])
low = im[int(0.3 * im.shape[0]):, :, :3]
print(int(((low[..., 0] > 0.85) & (low[..., 1] < 0.15) & (low[..., 2] < 0.15)).sum()))
EOF2
}
nf=$(red_pixels "$work/fold.png")
n0=$(red_pixels "$work/shapes.png")
[ "${nf:-0}" -gt 20 ] && [ "${n0:-1}" -eq 0 ] && ok ||
    bad "red crossing markers: $nf red pixels on the folded figure, $n0 on the plain one"
run "$py" "$an/plot_maps.py" "$work/sweep.h5" "$work/maps" --case loop_c --times 5 25
png "$work/maps.png"

# Pixel counts in a PNG: "red" (r above g and b by 0.3: RdBu's positive half; viridis,
# the shading and the black text have none), "blue" (b above r by 0.3 and g by 0.15),
# "dark" (all three below 0.1: the scale bar and text), within the fraction box
# x0 x1 y0 y1 of the image (y from the top).
pixels() {
    "$py" - "$@" <<'EOF2'
import sys
import matplotlib.image as mpimg
f, kind = sys.argv[1], sys.argv[2]
x0, x1, y0, y1 = (float(v) for v in sys.argv[3:7])
im = mpimg.imread(f)[..., :3]
H, W = im.shape[:2]
im = im[int(y0 * H):int(y1 * H), int(x0 * W):int(x1 * W)]
r, g, b = im[..., 0], im[..., 1], im[..., 2]
m = {"red": (r > g + 0.3) & (r > b + 0.3), "blue": (b > r + 0.3) & (b > g + 0.15),
     "dark": (r < 0.1) & (g < 0.1) & (b < 0.1)}[kind]
print(int(m.sum()))
EOF2
}
# One line on stderr and a non-zero exit for a refused option.
refused() {
    local want=$1
    shift
    "$@" >"$work/out" 2>"$work/err"
    local rc=$?
    if [ $rc -ne 0 ] && [ "$(wc -l <"$work/err")" -eq 1 ] && grep -q -- "$want" "$work/err"; then
        ok
    else
        bad "refused option: $* (exit $rc, wanted one line with '$want')"; cat "$work/err" >&2
    fi
}

# plot_shapes --color K: faces on a diverging map (red and blue on the panels, left of the
# colour bar); the w figure has no red there.  A bad --color is refused in one line.
run "$py" "$an/plot_shapes.py" "$work/run.h5" "$work/shapesK" --times 5 20 --color K
png "$work/shapesK.png"
kr=$(pixels "$work/shapesK.png" red 0 0.78 0.15 1)
kb=$(pixels "$work/shapesK.png" blue 0 0.78 0.15 1)
wr=$(pixels "$work/shapes.png" red 0 0.78 0.15 1)
[ "${kr:-0}" -gt 200 ] && [ "${kb:-0}" -gt 50 ] && [ "${wr:-1}" -eq 0 ] && ok ||
    bad "--color K: $kr red and $kb blue pixels on the K panels, $wr red on the w panels"
refused "--color must be w or K" "$py" "$an/plot_shapes.py" "$work/run.h5" "$work/x" --color z
refused "--klim must be > 0" "$py" "$an/plot_shapes.py" "$work/run.h5" "$work/x" --color K --klim -1
# The scale bar (in rho0) under the side views: dark pixels in the lower third that
# --no-scale-bar removes (a bar ~4 px thick and ~60 px long per panel, and its label).
run "$py" "$an/plot_shapes.py" "$work/run.h5" "$work/shapes_nobar" --times 5 20 --no-scale-bar
d1=$(pixels "$work/shapes.png" dark 0 0.78 0.7 1)
d0=$(pixels "$work/shapes_nobar.png" dark 0 0.78 0.7 1)
[ $((${d1:-0} - ${d0:-0})) -gt 300 ] && ok ||
    bad "scale bar: $d1 dark pixels in the side row with it, $d0 without"

# Known answers for the K colour limits, computed here from the file: one range over the
# drawn times (the 99th percentile of |K| over interior nodes), or with --per-time-limits
# that time's own, each symmetric about 0.  The same figures' text must be at least 1/80
# of the figure's width (tick labels included), at 4 panels where 10 pt is too small.
"$py" - "$an" "$work/sweep.h5" "$work/cap" <<'EOF2' >"$work/log" 2>&1 && ok || { bad "K limits or text sizes"; cat "$work/log" >&2; }
import sys
import numpy as np
import h5py
sys.path.insert(0, sys.argv[1])
import vmresult as vr
figs = []
save0 = vr.save
def save(fig, prefix, dpi=120, formats=None):
    figs.append((fig, dpi))
    return save0(fig, prefix, dpi, ["png"])
vr.save = save
import plot_maps
import plot_shapes
with h5py.File(sys.argv[2], "r") as f:
    t = list(f["loop_c/flow/time"][...])
    K = f["loop_c/shape/gaussian_curvature"][...]
    inner = f["loop_c/mesh/boundary"][...] == 0
want_one = lambda js: np.percentile(np.abs(np.concatenate([K[j][inner] for j in js])), 99)
js = [t.index(1.0), t.index(12.0)]
run = vr.open_run(sys.argv[2], "loop_c")
bad = []
for per_time in (False, True):
    plot_maps.plot_maps(run, [1, 12], sys.argv[3], per_time=per_time)
    fig = figs[-1][0]
    maps = [ax for ax in fig.axes if ax.collections and ax.collections[0].get_cmap().name == "RdBu_r"]
    if len(maps) != 2:
        bad.append("%d K panels" % len(maps))
        continue
    for ax, j in zip(maps, js):
        lo, hi = ax.collections[0].get_clim()
        want = want_one([j] if per_time else js)
        if not (abs(lo + hi) <= 1e-12 * hi and abs(hi - want) <= 1e-12 * want):
            bad.append("per_time=%s t=%g: clim %g %g, want -%g %g" % (per_time, t[j], lo, hi, want, want))
if want_one(js[:1]) > 0.5 * want_one(js):
    bad.append("the test needs t = 1 to have much smaller K than t = 12")
for fn, kw in ((plot_maps.plot_maps, {}), (plot_maps.plot_maps, dict(per_time=True)),
               (plot_shapes.plot_shapes, {}), (plot_shapes.plot_shapes, dict(color="K"))):
    fn(run, [1, 8, 16, 24], sys.argv[3], **kw)
    fig, dpi = figs[-1]
    width_px = fig.get_figwidth() * dpi
    # The text drawn: figure texts, each axes' texts and title, and for axes that show
    # their axis the labels, offset texts and the tick labels within the view.
    drawn = list(fig.texts) + [fig._suptitle]
    for ax in fig.axes:
        drawn += list(ax.texts) + [ax.title]
        if ax.axison:
            for axis in (ax.xaxis, ax.yaxis):
                drawn += [axis.label, axis.get_offset_text()]
                drawn += [tk.label1 for tk in axis._update_ticks()]
                drawn += [tk.label2 for tk in axis._update_ticks()]
    for tx in drawn:
        if tx is None or not tx.get_visible() or not tx.get_text().strip():
            continue
        px = tx.get_fontsize() * dpi / 72.0
        if px < width_px / 80.0:
            bad.append("%s %s: %r is %.1f px high in a %.0f px wide figure"
                       % (fn.__name__, kw, tx.get_text(), px, width_px))
print("\n".join(bad))
sys.exit(1 if bad else 0)
EOF2
# ... and in the picture: at t = 1 (K far below t = 12's) the K panel is near white on the
# shared range and coloured on its own (bottom-left quarter, above any colour bar).
run "$py" "$an/plot_maps.py" "$work/sweep.h5" "$work/maps_shared" --case loop_c --times 1 12
run "$py" "$an/plot_maps.py" "$work/sweep.h5" "$work/maps_pertime" --case loop_c --times 1 12 --per-time-limits
cs=$(( $(pixels "$work/maps_shared.png" red 0.05 0.4 0.55 0.8) + $(pixels "$work/maps_shared.png" blue 0.05 0.4 0.55 0.8) ))
cp=$(( $(pixels "$work/maps_pertime.png" red 0.05 0.4 0.5 0.75) + $(pixels "$work/maps_pertime.png" blue 0.05 0.4 0.5 0.75) ))
echo "per-time-limits: t = 1 K panel, $cp saturated pixels on its own range, $cs on one range"
[ "$cp" -gt $((3 * cs + 100)) ] && ok ||
    bad "--per-time-limits: $cp saturated pixels on the t = 1 K panel, $cs with one range"
refused "--kpercentile must lie in" "$py" "$an/plot_maps.py" "$work/sweep.h5" "$work/x" --case loop_c \
    --kpercentile 0
refused "exclude each other" "$py" "$an/plot_maps.py" "$work/sweep.h5" "$work/x" --case loop_c \
    --klim 0.1 --per-time-limits

# A flow-only result (no /shape): plot_maps draws the w row alone (no diverging colours,
# about half the height of the two-row figure); plot_shapes refuses it in one line;
# plot_all draws its design and its maps and succeeds.
run "$py" "$an/make_synthetic_result.py" --t-end 30 "$work/flow.h5" --flow-only
run "$py" "$an/plot_maps.py" "$work/flow.h5" "$work/maps_flow" --times 5 25
png "$work/maps_flow.png"
"$py" - "$work/maps_flow.png" "$work/maps.png" <<'EOF2' && ok || bad "flow-only map: not one row of w"
import sys
import matplotlib.image as mpimg
a, b = mpimg.imread(sys.argv[1])[..., :3], mpimg.imread(sys.argv[2])[..., :3]
red = ((a[..., 0] > a[..., 1] + 0.3) & (a[..., 0] > a[..., 2] + 0.3)).sum()
sys.exit(0 if red == 0 and a.shape[1] == b.shape[1] and a.shape[0] < 0.65 * b.shape[0] else 1)
EOF2
refused "no /shape/positions" "$py" "$an/plot_shapes.py" "$work/flow.h5" "$work/x"
run "$py" "$an/plot_all.py" "$work/flow.h5" --out "$work/flow_figs" --png-only --times 5 25
n=$(ls "$work/flow_figs"/*.png 2>/dev/null | wc -l)
[ "$n" -eq 2 ] && [ -f "$work/flow_figs/maps_flow.png" ] && ok || bad "plot_all on a flow-only file wrote $n PNGs"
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
