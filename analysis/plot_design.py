#!/usr/bin/python3
"""The vein layout on the flat sheet: every edge a thin grey line, major edges
(/design/major) dark and thick, line width growing with log conductance log(1/R) so
per-edge designs (the inverse design's) show their grading too; the source node is a red
marker.  For a run file one panel; for a sweep file a grid of small panels, one per case
(or those picked with --family / --cases), titled with the case and R_maj / R_min.

  plot_design.py RESULT.h5 OUT_PREFIX [--family leaf] [--cases fork_a fork_c]
writes OUT_PREFIX.png and OUT_PREFIX.pdf.
"""
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vmresult as vr  # noqa: E402

vr.use_agg()
import numpy as np  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

MINOR_WIDTH = 0.35   # points
MAJOR_WIDTH = (1.2, 3.0)  # points, at the smallest and largest major conductance


def edge_widths(R, major, scale=1.0):
    """Line widths: minor edges thin; the rest from log conductance, mapped linearly from
    the smallest to the largest conductance in the design onto MAJOR_WIDTH."""
    g = np.log(1.0 / np.asarray(R, float))
    lo, hi = g.min(), g.max()
    widths = np.full(len(R), MINOR_WIDTH)
    if hi > lo:
        frac = (g - lo) / (hi - lo)
        graded = MINOR_WIDTH + frac * (MAJOR_WIDTH[1] - MINOR_WIDTH)
        widths = np.where(major, np.maximum(graded, MAJOR_WIDTH[0]), np.maximum(graded, MINOR_WIDTH))
    return widths * scale


def draw_design(ax, run, scale=1.0):
    d = run.design()
    segs = run.xy[run.edges]
    if d is None:
        ax.add_collection(LineCollection(segs, colors="0.75", linewidths=MINOR_WIDTH * scale))
        ax.set_title("%s (no /design)" % run.name, fontsize=8)
    else:
        major = d["major"]
        widths = edge_widths(d["resistance"], major, scale)
        ax.add_collection(LineCollection(segs[~major], colors="0.72", linewidths=widths[~major]))
        if major.any():
            ax.add_collection(LineCollection(segs[major], colors="#1f3d7a",
                                             linewidths=widths[major], capstyle="round"))
        rmaj, rmin = d.get("R_maj"), d.get("R_min")
        sub = ("R_maj %.3g, R_min %.3g" % (rmaj, rmin) if major.any() and rmaj is not None
               else "R = %.3g" % float(np.median(d["resistance"])))
        ax.set_title("%s\n%s" % (run.name, sub), fontsize=8)
    ax.plot(*run.xy[run.source], marker="o", color="#d62728", ms=4.5 * math.sqrt(scale),
            zorder=5, clip_on=False)
    pad = 0.6
    ax.set_xlim(run.xy[:, 0].min() - pad, run.xy[:, 0].max() + pad)
    ax.set_ylim(run.xy[:, 1].min() - pad, run.xy[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.set_axis_off()


def plot_design(runs, prefix, dpi=120, ncols=None):
    n = len(runs)
    if n == 1:
        fig, ax = plt.subplots(figsize=(5.5, 4.6), constrained_layout=True)
        draw_design(ax, runs[0], scale=1.6)
        ax.set_title(ax.get_title().replace("\n", ": "), fontsize=10)
    else:
        ncols = ncols or min(n, 5)
        nrows = int(math.ceil(n / ncols))
        fig, axes = plt.subplots(nrows, ncols, figsize=(2.3 * ncols, 2.2 * nrows),
                                 squeeze=False, constrained_layout=True)
        for ax in axes.flat[n:]:
            ax.set_axis_off()
        for ax, run in zip(axes.flat, runs):
            draw_design(ax, run)
        fig.suptitle("Vein layouts (major veins dark, width ~ log conductance; source red)",
                     fontsize=10)
    out = vr.save(fig, prefix, dpi)
    plt.close(fig)
    return out


def main(argv=None):
    ap = vr.figure_parser(__doc__, "only this case of a sweep file")
    ap.add_argument("--cases", nargs="+", help="only these cases of a sweep file")
    ap.add_argument("--family", help="only cases whose name starts with this")
    ap.add_argument("--ncols", type=int, help="panels per row of the grid (default up to 5)")
    a = ap.parse_args(argv)
    try:
        cases = [a.case] if a.case else a.cases
        runs = vr.open_runs([a.result], cases, a.family)
        if not runs:
            vr.fail("no case matches in %s" % a.result)
        for p in plot_design(runs, a.prefix, a.dpi, a.ncols):
            print(p)
    except vr.ResultError as e:
        vr.fail(str(e))
    return 0


if __name__ == "__main__":
    sys.exit(main())
