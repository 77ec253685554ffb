#!/usr/bin/python3
"""2D hexagonal maps on the flat sheet (/mesh/xy) of relative fluid content w (top row) and
Gaussian curvature K (bottom row) at chosen times, interpolated linearly over the mesh
triangles (tripcolor, gouraud shading).  K uses a diverging map centred at 0 with limits
symmetric about it (the 99th percentile of |K| over interior nodes at the drawn times, or
--klim; arrows on the colour bar when some values lie beyond);
one colour bar per row, shared by its panels.  The source node is marked.

  plot_maps.py RESULT.h5 OUT_PREFIX [--case loop_c] [--times 5 10 25 50]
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

W_CMAP = "viridis"
K_CMAP = "RdBu_r"


def k_limit(run, idx, klim=None, percentile=99.0):
    """Colour limit of K and whether some values lie beyond it.  The default is a high
    percentile of |K| over interior nodes, not the maximum: angle deficits spike at a few
    nodes (vein junctions, creases) and would wash out the rest of the map."""
    absK = np.concatenate([np.abs(run.curvature(j)[run.interior]) for j in idx])
    m = klim if klim else float(np.percentile(absK, percentile)) if absK.size else 0.0
    if not m > 0:
        m = float(absK.max()) if absK.size and absK.max() > 0 else 1.0
    return m, bool(absK.size and absK.max() > m)


def draw_map(ax, tri, values, run, cmap, vmin, vmax):
    pc = ax.tripcolor(tri, values, shading="gouraud", cmap=cmap, vmin=vmin, vmax=vmax,
                      rasterized=True)
    ax.plot(*run.xy[run.source], marker=">", color="k", ms=5, clip_on=False)
    ax.set_aspect("equal")
    ax.set_axis_off()
    return pc


def plot_maps(run, times, prefix, dpi=120, klim=None, percentile=99.0, panel=2.6):
    idx = [run.time_index(t, "shape/gaussian_curvature") for t in times]
    tri = mtri.Triangulation(run.xy[:, 0], run.xy[:, 1], run.faces)
    kmax, clipped = k_limit(run, idx, klim, percentile)
    n = len(idx)
    ext = np.ptp(run.xy, axis=0)
    h = panel * ext[1] / ext[0]
    fig, axes = plt.subplots(2, n, figsize=(panel * n + 1.2, 2 * h + 0.9), squeeze=False,
                             gridspec_kw=dict(left=0.06, right=0.88, top=0.86, bottom=0.03,
                                              wspace=0.05, hspace=0.12))
    for c, j in enumerate(idx):
        pw = draw_map(axes[0, c], tri, run.relative_fluid(j), run, W_CMAP, 0.0, 1.0)
        pk = draw_map(axes[1, c], tri, run.curvature(j), run, K_CMAP, -kmax, kmax)
        axes[0, c].set_title("t = %g" % run.times[j], fontsize=10)
    for r, label in enumerate(("w", "K")):
        axes[r, 0].text(-0.08, 0.5, label, transform=axes[r, 0].transAxes, fontsize=12,
                        ha="right", va="center")
    cb = fig.colorbar(pw, ax=list(axes[0]), fraction=0.03, pad=0.02,
                      extend=vr.w_extend([run.relative_fluid(j) for j in idx]))
    cb.set_label("relative fluid content w", fontsize=9)
    cb = fig.colorbar(pk, ax=list(axes[1]), fraction=0.03, pad=0.02, extend="both" if clipped
                      else "neither")
    cb.set_label("Gaussian curvature K", fontsize=9)
    cb.formatter.set_powerlimits((-2, 3))
    cb.update_ticks()
    fig.suptitle("%s: fluid and curvature on the flat sheet, %s" % (run.name, vr.tau_text(run)),
                 fontsize=11)
    out = vr.save(fig, prefix, dpi)
    plt.close(fig)
    return out


def main(argv=None):
    ap = vr.figure_parser(__doc__, "case group of a sweep file, e.g. loop_c", times=True)
    ap.add_argument("--klim", type=float, help="K colour range is -KLIM .. KLIM "
                    "(default: a percentile of |K| over interior nodes at the drawn times)")
    ap.add_argument("--kpercentile", type=float, default=99.0,
                    help="percentile of |K| for the default K range (default 99; 100 = max)")
    a = ap.parse_args(argv)
    try:
        run = vr.open_run(a.result, a.case)
        run.warn_if_partial()
        times = a.times or run.default_times("shape/gaussian_curvature")
        for p in plot_maps(run, times, a.prefix, a.dpi, a.klim, a.kpercentile):
            print(p)
    except vr.ResultError as e:
        vr.fail(str(e))
    return 0


if __name__ == "__main__":
    sys.exit(main())
