#!/usr/bin/python3
"""3D renders of a run's shapes at chosen times: a front view (top row) and a side view
(bottom row) per time, surface triangles coloured by relative fluid content w (one colour
bar for all panels), equal aspect, tau in the title.

Each shape is centred and rotated into its principal frame (largest-variance axis = x,
smallest = up), with signs tied to the flat sheet, so the views compare across times.
All panels share one box (the largest extent over the chosen times), so sizes compare too.
A shape that passes through itself (/shape/self_intersections > 0 at that time) is no
physical shape: its panel title says so and red markers sit on the triangles involved
(those crossed by an edge that shares no node with them, and those holding such an edge).
A shape that is an unstable equilibrium (/shape/stable = 0: a saddle, with
mechanics.escape = false) is no state a real sheet keeps either: its title says UNSTABLE.

  plot_shapes.py RESULT.h5 OUT_PREFIX [--case fork_c] [--times 5 10 25 50]
writes OUT_PREFIX.png and OUT_PREFIX.pdf.
"""
import sys
import os

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vmresult as vr  # noqa: E402

vr.use_agg()
import numpy as np  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import colors as mcolors  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

# (elevation, azimuth) in degrees.  Front: across the long axis from slightly above;
# side: along the long axis (source end away from the viewer), which shows the profile.
FRONT_VIEW = (28.0, -62.0)
SIDE_VIEW = (6.0, 0.0)
W_CMAP = "viridis"
K_CMAP = "RdBu_r"


def canonical_shape(run, j):
    return vr.canonical_frame(run.positions(j), run.xy)


def shared_limits(shapes, pad=0.02):
    """One box for several shapes: centred, half-widths the largest over all of them, with
    the up extent kept at least 4 % of the long one so a flat sheet still has a box."""
    half = np.max([np.abs(p).max(axis=0) for p in shapes], axis=0) * (1 + pad)
    half[2] = max(half[2], 0.04 * half[0])
    return [(-h, h) for h in half]


def face_colours(run, w, norm, cmap, tri_pos, shade=True):
    """RGBA per face from the mean w of its nodes; with `shade`, a gentle Lambert term
    (70-100 % brightness) so the relief reads without changing the hue much."""
    fw = w[run.faces].mean(axis=1)
    rgba = plt.get_cmap(cmap)(norm(fw))
    if shade:
        n = np.cross(tri_pos[:, 1] - tri_pos[:, 0], tri_pos[:, 2] - tri_pos[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-300
        light = np.array([-0.4, -0.5, 0.77])
        light /= np.linalg.norm(light)
        lam = np.abs(n @ light)
        rgba[:, :3] *= (0.7 + 0.3 * lam)[:, None]
    return rgba


CROSSING_COLOUR = "red"


def draw_shape(ax, run, pos, w, norm, cmap, limits, view, shade=True, zoom=1.45, marked=None):
    """Draws one shape (canonical coordinates, N x 3) on a 3D axis; `marked` (a boolean
    per face, or None) puts a red marker on each marked triangle."""
    tri = pos[run.faces]
    fc = face_colours(run, w, norm, cmap, tri, shade)
    if marked is not None and marked.any():
        c = tri[marked].mean(axis=1)
        ax.scatter(c[:, 0], c[:, 1], c[:, 2], s=14, c=CROSSING_COLOUR, depthshade=False,
                   zorder=10)
    # Edges in the face colour close the hairline gaps antialiasing leaves between faces.
    pc = Poly3DCollection(tri, facecolors=fc, edgecolors=fc, linewidths=0.3)
    # Rasterised in vector output: 1792 tiny polygons per panel make huge, slow PDFs.
    pc.set_rasterized(True)
    ax.add_collection3d(pc)
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_zlim(*limits[2])
    # Zoom: matplotlib leaves a wide empty margin around a 3D box by default.
    ax.set_box_aspect([hi - lo for lo, hi in limits], zoom=zoom)
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_axis_off()
    ax.set_proj_type("ortho")


def w_norm(run, idx, wlim):
    if wlim:
        return mcolors.Normalize(*wlim), vr.w_extend([run.relative_fluid(j) for j in idx], *wlim)
    ext = vr.w_extend([run.relative_fluid(j) for j in idx])
    return mcolors.Normalize(0.0, 1.0), ext


def k_norm(run, idx, klim=None, percentile=99.0):
    """K on a diverging map centred on 0 with symmetric limits: -m .. m, m a percentile of
    |K| over interior nodes at the drawn times (vr.k_limit) or klim."""
    m, clipped = vr.k_limit(run, idx, klim, percentile)
    return mcolors.Normalize(-m, m), "both" if clipped else "neither"


def nice_length(span, fraction=0.3):
    """A round length (1, 2 or 5 times a power of ten) no longer than fraction * span."""
    target = max(fraction * span, 1e-300)
    p = 10.0 ** np.floor(np.log10(target))
    return max(m * p for m in (1.0, 2.0, 5.0) if m * p <= target * (1 + 1e-12))


SCALE_COLOUR = "black"


def draw_scale_bar(ax, limits, rho0, fontsize):
    """A bar along the sheet's middle axis (y, the horizontal of the side view) at the
    bottom of the shared box, labelled in multiples of rho0."""
    (x0, x1), (y0, y1), (z0, z1) = limits
    L = nice_length((y1 - y0) / rho0) * rho0
    ya, yb = y0 + 0.05 * (y1 - y0), y0 + 0.05 * (y1 - y0) + L
    x, z = x1, z0
    ax.plot([x, x], [ya, yb], [z, z], color=SCALE_COLOUR, lw=2.5, solid_capstyle="butt",
            zorder=20)
    ax.text(x, 0.5 * (ya + yb), z - 0.04 * (y1 - y0), r"%g $\rho_0$" % (L / rho0),
            ha="center", va="top", fontsize=fontsize, color=SCALE_COLOUR, zorder=20)
    return L / rho0


COLOR_FIELDS = ("w", "K")


def plot_shapes(run, times, prefix, dpi=120, wlim=None, front=FRONT_VIEW, side=SIDE_VIEW,
                shade=True, panel=2.6, color="w", klim=None, kpercentile=99.0, scale_bar=True):
    """color "w": faces coloured by relative fluid w (0 .. 1 or wlim, viridis); "K": by
    Gaussian curvature K on a diverging map centred on 0 with symmetric limits (klim, or
    the kpercentile-th percentile of |K| over interior nodes at the drawn times)."""
    if color not in COLOR_FIELDS:
        raise vr.ResultError("--color must be w or K, not %r" % color)
    idx = [run.time_index(t, "shape/positions") for t in times]
    if color == "K":
        run._series("shape/gaussian_curvature")
        idx = [run.time_index(t, "shape/gaussian_curvature") for t in times]
    shapes = [canonical_shape(run, j) for j in idx]
    limits = shared_limits(shapes)
    if color == "w":
        norm, extend = w_norm(run, idx, wlim)
        cmap, field, label = W_CMAP, run.relative_fluid, "relative fluid content w"
    else:
        norm, extend = k_norm(run, idx, klim, kpercentile)
        cmap, field, label = K_CMAP, run.curvature, "Gaussian curvature K"
    n = len(idx)
    aspect = (limits[0][1] - limits[0][0]) / (limits[1][1] - limits[1][0])
    # The side view of a long sheet is low: its row gets less height than the front row,
    # but enough that the profile and the scale bar read.
    figw = panel * n + 1.6
    sz = vr.text_sizes(figw)
    top = 0.2 + 2.6 * sz["title"] / 72.0
    figh = panel * 1.8 / max(1.0, aspect / 1.3) + top + 0.1
    fig = plt.figure(figsize=(figw, figh))
    right = 1 - 1.45 / figw
    gs = fig.add_gridspec(2, n, height_ratios=[1, 0.8], left=0.3 / figw, right=right,
                          top=1 - top / figh, bottom=0.02, wspace=0.02, hspace=0.0)
    for c, (j, p) in enumerate(zip(idx, shapes)):
        v = field(j)
        n_self = run.self_intersections(j)
        unstable = run.stable(j) == 0
        if unstable:
            print("warning: t = %g: the shape is an unstable equilibrium (/shape/stable = 0)"
                  % run.times[j], file=sys.stderr)
        marked = None
        if n_self:
            marked, found = vr.crossing_faces(p, run.edges, run.faces)
            print("warning: t = %g: the sheet passes through itself (%d crossings stored, %d "
                  "found); %d triangles marked %s" % (run.times[j], n_self, found, marked.sum(),
                                                      CROSSING_COLOUR), file=sys.stderr)
        # Seen along its long axis the box's projection is narrow: zoom the side view more.
        for r, (view, zoom) in enumerate(((front, 1.3), (side, 2.0))):
            ax = fig.add_subplot(gs[r, c], projection="3d")
            draw_shape(ax, run, p, v, norm, cmap, limits, view, shade, zoom, marked)
            if r == 1 and scale_bar:
                draw_scale_bar(ax, limits, run.rho0, sz["tick"])
            if r == 0:
                conv = run.converged(j)
                ax.set_title("t = %g%s%s%s" % (run.times[j], "" if conv in (None, True)
                                               else " (not converged)",
                                               "\nSELF-INTERSECTING" if n_self else "",
                                               "\nUNSTABLE" if unstable else ""),
                             fontsize=sz["title"], pad=0,
                             color=CROSSING_COLOUR if n_self or unstable else "black")
    fig.text(0.06 / figw, 0.65, "front", rotation=90, fontsize=sz["label"], va="center")
    fig.text(0.06 / figw, 0.2, "side", rotation=90, fontsize=sz["label"], va="center")
    cax = fig.add_axes([right + 0.2 / figw, 0.15, 0.16 / figw, 0.6])
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    cb = fig.colorbar(sm, cax=cax, extend=extend)
    if color == "K":
        cb.formatter.set_powerlimits((-2, 3))
        cb.update_ticks()
    vr.style_colorbar(cb, sz, label)
    fig.suptitle("%s: shapes coloured by %s, %s" % (run.name, color, vr.tau_text(run)),
                 fontsize=sz["title"] * 1.1)
    out = vr.save(fig, prefix, dpi)
    plt.close(fig)
    return out


def main(argv=None):
    ap = vr.figure_parser(__doc__, "case group of a sweep file, e.g. fork_c", times=True)
    ap.add_argument("--wlim", type=float, nargs=2, metavar=("LO", "HI"),
                    help="colour range of w (default 0 1)")
    ap.add_argument("--front", type=float, nargs=2, default=FRONT_VIEW, metavar=("ELEV", "AZIM"),
                    help="front view angles in degrees (default %g %g)" % FRONT_VIEW)
    ap.add_argument("--side", type=float, nargs=2, default=SIDE_VIEW, metavar=("ELEV", "AZIM"),
                    help="side view angles in degrees (default %g %g)" % SIDE_VIEW)
    ap.add_argument("--no-shade", action="store_true", help="flat colours, no lighting")
    ap.add_argument("--color", default="w", metavar="w|K",
                    help="colour the faces by relative fluid w (default) or by Gaussian "
                    "curvature K (diverging map centred on 0, symmetric limits)")
    ap.add_argument("--klim", type=float, help="with --color K: the range is -KLIM .. KLIM "
                    "(default: a percentile of |K| over interior nodes at the drawn times)")
    ap.add_argument("--kpercentile", type=float, default=99.0,
                    help="with --color K: percentile of |K| for the default range (default 99)")
    ap.add_argument("--no-scale-bar", action="store_true",
                    help="leave out the scale bar (in units of rho0) under the side views")
    a = ap.parse_args(argv)
    if a.color not in COLOR_FIELDS:
        vr.fail("--color must be w or K, not %r" % a.color)
    if a.klim is not None and not a.klim > 0:
        vr.fail("--klim must be > 0, not %g" % a.klim)
    if not 0 < a.kpercentile <= 100:
        vr.fail("--kpercentile must lie in (0, 100], not %g" % a.kpercentile)
    try:
        run = vr.open_run(a.result, a.case)
        run.warn_if_partial()
        times = a.times or run.default_times("shape/positions")
        for p in plot_shapes(run, times, a.prefix, a.dpi, a.wlim, a.front, a.side, not a.no_shade,
                             color=a.color, klim=a.klim, kpercentile=a.kpercentile,
                             scale_bar=not a.no_scale_bar):
            print(p)
    except vr.ResultError as e:
        vr.fail(str(e))
    return 0


if __name__ == "__main__":
    sys.exit(main())
