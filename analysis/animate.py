#!/usr/bin/python3
"""A GIF of a run's shapes over time, drawn with the renderer of plot_shapes.py (canonical
frame, faces coloured by relative fluid content, one fixed box and colour bar for all
frames so motion and growth are real).  Needs Pillow (Debian: python3-pil) for
matplotlib's PillowWriter; without it the script says so and exits with status 2.

  animate.py RESULT.h5 OUT_PREFIX [--case fork_c] [--every 2] [--fps 8] [--view ELEV AZIM]
writes OUT_PREFIX.gif.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vmresult as vr  # noqa: E402

vr.use_agg()
import numpy as np  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import colors as mcolors  # noqa: E402

import plot_shapes as ps  # noqa: E402


def have_pillow():
    try:
        import PIL  # noqa: F401
        return True
    except ImportError:
        return False


def animate(run, prefix, every=1, fps=8, view=ps.FRONT_VIEW, t_min=None, t_max=None, dpi=80,
            shade=True):
    from matplotlib.animation import PillowWriter
    n = run.n_rows("shape/positions")
    idx = [j for j in range(0, min(n, run.n_times), max(1, every))
           if (t_min is None or run.times[j] >= t_min) and (t_max is None or run.times[j] <= t_max)]
    if not idx:
        raise vr.ResultError("%s%s: no stored shape in the chosen time range" % (run.path, run.group))
    shapes = [ps.canonical_shape(run, j) for j in idx]
    limits = ps.shared_limits(shapes)
    norm = mcolors.Normalize(0.0, 1.0)
    fig = plt.figure(figsize=(6.4, 4.4))
    ax = fig.add_axes([0.0, 0.0, 0.86, 0.9], projection="3d")
    cax = fig.add_axes([0.88, 0.15, 0.025, 0.65])
    cb = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=ps.W_CMAP), cax=cax)
    cb.set_label("relative fluid content w")
    title = fig.suptitle("")
    d = os.path.dirname(prefix)
    if d:
        os.makedirs(d, exist_ok=True)
    path = prefix + ".gif"
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, path, dpi):
        for j, p in zip(idx, shapes):
            ax.cla()
            ps.draw_shape(ax, run, p, run.relative_fluid(j), norm, ps.W_CMAP, limits, view,
                          shade, zoom=1.3)
            title.set_text("%s   t = %g   %s" % (run.name, run.times[j], vr.tau_text(run)))
            writer.grab_frame()
    plt.close(fig)
    return [path], len(idx)


def main(argv=None):
    ap = vr.figure_parser(__doc__, "case group of a sweep file",
                          prefix_help="output prefix: writes PREFIX.gif", dpi=80)
    ap.add_argument("--every", type=int, default=1, help="use every n-th output time (default 1)")
    ap.add_argument("--fps", type=float, default=8, help="frames per second (default 8)")
    ap.add_argument("--t-min", type=float, help="first time to show")
    ap.add_argument("--t-max", type=float, help="last time to show")
    ap.add_argument("--view", type=float, nargs=2, default=ps.FRONT_VIEW, metavar=("ELEV", "AZIM"),
                    help="view angles in degrees (default %g %g)" % ps.FRONT_VIEW)
    a = ap.parse_args(argv)
    if not have_pillow():
        sys.stderr.write("animate.py: Pillow is not installed (Debian: apt-get install "
                         "python3-pil); matplotlib needs it to write GIFs\n")
        return 2
    try:
        run = vr.open_run(a.result, a.case)
        run.warn_if_partial()
        out, n = animate(run, a.prefix, a.every, a.fps, a.view, a.t_min, a.t_max, a.dpi)
        for p in out:
            print("%s (%d frames)" % (p, n))
    except vr.ResultError as e:
        vr.fail(str(e))
    return 0


if __name__ == "__main__":
    sys.exit(main())
