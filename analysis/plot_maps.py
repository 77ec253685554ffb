#!/usr/bin/python3
"""2D hexagonal maps on the flat sheet (/mesh/xy) of relative fluid content w (top row) and
Gaussian curvature K (bottom row) at chosen times, interpolated linearly over the mesh
triangles (tripcolor, gouraud shading).  K uses a diverging map centred at 0 with limits
symmetric about it (the 99th percentile of |K| over interior nodes at the drawn times, or
--klim; arrows on the colour bar when some values lie beyond);
one colour bar per row, shared by its panels, or with --per-time-limits a range and a
colour bar per K panel.  The source node is marked.  A flow-only result (no /shape) gets
the w row alone.

  plot_maps.py RESULT.h5 OUT_PREFIX [--case loop_c] [--times 5 10 25 50] [--per-time-limits]
writes OUT_PREFIX.png and OUT_PREFIX.pdf.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vmresult as vr  # noqa: E402

vr.use_agg()
import numpy as np  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.tri as mtri  # noqa: E402
import matplotlib.ticker as mticker  # noqa: E402

W_CMAP = "viridis"
K_CMAP = "RdBu_r"


k_limit = vr.k_limit


def draw_map(ax, tri, values, run, cmap, vmin, vmax):
    pc = ax.tripcolor(tri, values, shading="gouraud", cmap=cmap, vmin=vmin, vmax=vmax,
                      rasterized=True)
    ax.plot(*run.xy[run.source], marker=">", color="k", ms=5, clip_on=False)
    ax.set_aspect("equal")
    ax.set_axis_off()
    return pc


def plot_maps(run, times, prefix, dpi=120, klim=None, percentile=99.0, panel=2.6,
              per_time=False):
    """w (top row) and K (bottom row) at the given times; a flow-only result (no
    /shape/gaussian_curvature) gets the w row alone.  With per_time, each K panel has its
    own symmetric limits (the percentile over that time's interior nodes) and its own
    colour bar, so that the small K of late or early times is visible; otherwise one
    range and one colour bar serve the whole row."""
    has_k = run.has("shape/gaussian_curvature")
    idx = [run.time_index(t, "shape/gaussian_curvature" if has_k else "flow/relative_fluid")
           for t in times]
    tri = mtri.Triangulation(run.xy[:, 0], run.xy[:, 1], run.faces)
    n = len(idx)
    rows = 2 if has_k else 1
    ext = np.ptp(run.xy, axis=0)
    h = panel * ext[1] / ext[0]
    figw = panel * n + 1.6
    sz = vr.text_sizes(figw)
    top_in = 0.25 + 2.6 * sz["title"] / 72.0
    # Per-time colour bars sit under their K panels: room for the bar and its ticks.
    bottom_in = 0.1 + (0.25 + 3.2 * sz["tick"] / 72.0 if has_k and per_time else 0.0)
    gap_in = 0.15 + 1.6 * sz["title"] / 72.0
    figh = rows * h + (rows - 1) * gap_in + top_in + bottom_in
    fig, axes = plt.subplots(rows, n, figsize=(figw, figh), squeeze=False,
                             gridspec_kw=dict(left=0.45 / figw, right=1 - 1.35 / figw,
                                              top=1 - top_in / figh, bottom=bottom_in / figh,
                                              wspace=0.05, hspace=gap_in / h))
    if has_k:
        kmax, clipped = k_limit(run, idx, klim, percentile)
    for c, j in enumerate(idx):
        pw = draw_map(axes[0, c], tri, run.relative_fluid(j), run, W_CMAP, 0.0, 1.0)
        axes[0, c].set_title("t = %g" % run.times[j], fontsize=sz["title"])
        if not has_k:
            continue
        if per_time:
            kmax, clipped = k_limit(run, [j], klim, percentile)
        pk = draw_map(axes[1, c], tri, run.curvature(j), run, K_CMAP, -kmax, kmax)
        if per_time:
            cb = fig.colorbar(pk, ax=axes[1, c], orientation="horizontal", fraction=0.08,
                              pad=0.04, aspect=12, extend="both" if clipped else "neither")
            cb.formatter.set_powerlimits((-2, 2))
            cb.locator = mticker.MaxNLocator(3, symmetric=True)
            cb.update_ticks()
            vr.style_colorbar(cb, sz, "")
    for r, label in enumerate(("w", "K")[:rows]):
        axes[r, 0].text(-0.04, 0.5, label, transform=axes[r, 0].transAxes,
                        fontsize=sz["title"] * 1.1, ha="right", va="center")
    cb = fig.colorbar(pw, ax=list(axes[0]), fraction=0.03, pad=0.02,
                      extend=vr.w_extend([run.relative_fluid(j) for j in idx]))
    vr.style_colorbar(cb, sz, "relative fluid content w")
    if has_k and not per_time:
        cb = fig.colorbar(pk, ax=list(axes[1]), fraction=0.03, pad=0.02, extend="both" if clipped
                          else "neither")
        cb.formatter.set_powerlimits((-2, 3))
        cb.update_ticks()
        vr.style_colorbar(cb, sz, "Gaussian curvature K")
    elif has_k:
        box = axes[1, -1].get_position()
        fig.text(1 - 0.75 / figw, box.y0 + 0.5 * box.height, "Gaussian curvature K\n(range per time)",
                 fontsize=sz["label"], rotation=90, ha="center", va="center")
    what = "fluid and curvature" if has_k else "fluid (flow-only result: no shapes)"
    fig.suptitle("%s: %s on the flat sheet, %s" % (run.name, what, vr.tau_text(run)),
                 fontsize=sz["title"] * 1.1)
    out = vr.save(fig, prefix, dpi)
    plt.close(fig)
    return out


def main(argv=None):
    ap = vr.figure_parser(__doc__, "case group of a sweep file, e.g. loop_c", times=True)
    ap.add_argument("--klim", type=float, help="K colour range is -KLIM .. KLIM "
                    "(default: a percentile of |K| over interior nodes at the drawn times)")
    ap.add_argument("--kpercentile", type=float, default=99.0,
                    help="percentile of |K| for the default K range (default 99; 100 = max)")
    ap.add_argument("--per-time-limits", action="store_true",
                    help="each K panel gets its own symmetric range (the percentile over that "
                    "time) and its own colour bar, so small K at early or late times shows")
    a = ap.parse_args(argv)
    if a.klim is not None and a.per_time_limits:
        vr.fail("--klim and --per-time-limits exclude each other (one range, or one per time)")
    if a.klim is not None and not a.klim > 0:
        vr.fail("--klim must be > 0, not %g" % a.klim)
    if not 0 < a.kpercentile <= 100:
        vr.fail("--kpercentile must lie in (0, 100], not %g" % a.kpercentile)
    try:
        run = vr.open_run(a.result, a.case)
        run.warn_if_partial()
        times = a.times or run.default_times("shape/gaussian_curvature"
                                             if run.has("shape/gaussian_curvature")
                                             else "flow/relative_fluid")
        for p in plot_maps(run, times, a.prefix, a.dpi, a.klim, a.kpercentile,
                           per_time=a.per_time_limits):
            print(p)
    except vr.ResultError as e:
        vr.fail(str(e))
    return 0


if __name__ == "__main__":
    sys.exit(main())
