#!/usr/bin/python3
"""Figures of an inverse design (veinmorph design ... -o OUT.h5): target and achieved Gaussian
curvature side by side, the error map, the objective against evaluations for every start, and
the best layout drawn on the sheet.

usage: /usr/bin/python3 analysis/plot_inverse.py OUT.h5 [-o PREFIX]
Writes PREFIX_maps.png, PREFIX_objective.png and PREFIX_layout.png (PREFIX defaults to OUT)."""
import argparse
import os
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vmresult as vr  # noqa: E402


def achieved_curvature(f, times):
    """K of the forward run of the best layout at the target times, or None."""
    if "forward/shape/gaussian_curvature" not in f:
        return None
    t = f["forward/flow/time"][:]
    K = f["forward/shape/gaussian_curvature"][:]
    rows = [int(np.argmin(np.abs(t - x))) for x in times]
    return K[rows]


# What an inverse-design file must hold for these figures.
NEEDED = ["mesh/xy", "mesh/edges", "mesh/faces", "mesh/boundary", "target/time",
          "target/gaussian_curvature", "trials/eval", "trials/start", "trials/objective"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", help="output of veinmorph design")
    ap.add_argument("-o", "--prefix", help="output prefix (default: the file without .h5)")
    a = ap.parse_args(argv)
    prefix = a.prefix or os.path.splitext(a.file)[0]
    try:
        f = h5py.File(a.file, "r")
    except OSError as e:
        vr.fail("cannot open %s: %s" % (a.file, e))
    with f:
        missing = [d for d in NEEDED if d not in f]
        if missing:
            vr.fail("%s is not a veinmorph design output (no /%s)" % (a.file, missing[0]))
        xy = f["mesh/xy"][:]
        edges = f["mesh/edges"][:]
        faces = f["mesh/faces"][:]
        interior = f["mesh/boundary"][:] == 0
        times = f["target/time"][:]
        Kt = f["target/gaussian_curvature"][:]
        Ka = achieved_curvature(f, times)
        n = int(f["trials/eval"].shape[0])  # complete rows: 'eval' is written last
        start = f["trials/start"][:n]
        obj = f["trials/objective"][:n]
        order = f["trials/eval"][:n]
        # stage 1: the metric prestage (another model's objective), logged before the search;
        # a log written before the column existed has none.
        stage = f["trials/stage"][:n] if "trials/stage" in f else np.zeros(n, dtype=np.uint8)
        major = f["best/major"][:] if "best" in f else None
        resistance = f["best/resistance"][:] if "best" in f else None
        space = f["search"].attrs.get("space", b"") if "search" in f else b""
        space = space.decode() if isinstance(space, bytes) else str(space)
        best_obj = f["best"].attrs["objective"] if "best" in f else np.nan

    # Maps: target, achieved, error, one row per target time.
    if Ka is not None:
        T = len(times)
        fig, ax = plt.subplots(T, 3, figsize=(13, 3.6 * T), squeeze=False)
        for j in range(T):
            lim = np.max(np.abs(np.concatenate([Kt[j][interior], Ka[j][interior]])))
            for c, (K, title) in enumerate([(Kt[j], "target K*"), (Ka[j], "achieved K")]):
                m = ax[j, c].tripcolor(xy[:, 0], xy[:, 1], faces, np.where(interior, K, 0.0),
                                       shading="gouraud", cmap="RdBu_r", vmin=-lim, vmax=lim)
                ax[j, c].set_title(f"{title}, t = {times[j]:g}")
                fig.colorbar(m, ax=ax[j, c], shrink=0.8)
            err = np.where(interior, Ka[j] - Kt[j], 0.0)
            rel = np.linalg.norm(err[interior]) / np.linalg.norm(Kt[j][interior])
            # A perfect match keeps the colour scale of the target, so it reads as zero.
            lim = np.max(np.abs(err)) or np.max(np.abs(Kt[j][interior])) or 1.0
            m = ax[j, 2].tripcolor(xy[:, 0], xy[:, 1], faces, err, shading="gouraud",
                                   cmap="PuOr_r", vmin=-lim, vmax=lim)
            ax[j, 2].set_title(f"K - K*, relative L2 error {rel:.3g}")
            fig.colorbar(m, ax=ax[j, 2], shrink=0.8)
        for x in ax.flat:
            x.set_aspect("equal")
            x.set_xticks([])
            x.set_yticks([])
        fig.tight_layout()
        fig.savefig(prefix + "_maps.png", dpi=110)
        plt.close(fig)

    # Objective against evaluations, every start, with its running best.
    fig, ax = plt.subplots(figsize=(8, 5))
    pre = stage != 0
    if pre.any():
        # Drawn at negative evaluation numbers: it runs before evaluation 0 of the search.
        idx = np.argsort(order[pre])
        y = obj[pre][idx]
        y = np.where(np.isfinite(y), y, np.nan)
        ax.plot(order[pre][idx] - pre.sum(), y, ".", ms=3, alpha=0.5, color="0.5")
        ax.plot(order[pre][idx] - pre.sum(), np.fmin.accumulate(np.nan_to_num(y, nan=np.inf)),
                "--", color="0.5", label="prestage (metric model)")
    for s in np.unique(start[~pre]):
        sel = (start == s) & ~pre
        idx = np.argsort(order[sel])
        y = obj[sel][idx]
        y = np.where(np.isfinite(y), y, np.nan)
        line, = ax.plot(order[sel][idx], y, ".", ms=3, alpha=0.5)
        ax.plot(order[sel][idx], np.fmin.accumulate(np.nan_to_num(y, nan=np.inf)), "-",
                color=line.get_color(), label=f"start {s}")
    ax.set_yscale("log")
    ax.set_xlabel("evaluation (within its start; the prestage before 0)")
    ax.set_ylabel("objective (sum of relative L2 errors)")
    ax.set_title(f"{n} trials, best {best_obj:.3g}")
    if len(np.unique(start)) <= 12:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(prefix + "_objective.png", dpi=110)
    plt.close(fig)

    # The layout: minor edges thin and grey, major edges thick; a continuous layout (the
    # edges space) with line widths by conductance, 1/R, on a log scale.
    if major is not None:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        if space == "edges" and resistance is not None:
            lg = np.log(1.0 / resistance)
            span = lg.max() - lg.min()
            u = (lg - lg.min()) / span if span > 0 else np.zeros_like(lg)
            segs = [xy[[a_, b_]] for a_, b_ in edges]
            from matplotlib.collections import LineCollection
            lc = LineCollection(segs, linewidths=0.3 + 3.2 * u, cmap="viridis")
            lc.set_array(np.log10(1.0 / resistance))
            ax.add_collection(lc)
            fig.colorbar(lc, ax=ax, shrink=0.8, label="log10 conductance 1/R")
            title = (f"best layout (continuous, {len(resistance)} edges), "
                     f"R {resistance.min():.3g} .. {resistance.max():.3g}, "
                     f"objective {best_obj:.3g}")
        else:
            for e, (a_, b_) in enumerate(edges):
                big = major[e] != 0
                ax.plot(xy[[a_, b_], 0], xy[[a_, b_], 1], "-", color="C3" if big else "0.8",
                        lw=2.5 if big else 0.5, zorder=2 if big else 1)
            title = f"best layout: {int(major.sum())} major edges, objective {best_obj:.3g}"
        src = xy[np.argmin(np.abs(xy[:, 1]) + xy[:, 0] * 1e-3)]
        ax.plot(src[0], src[1], "ko", ms=6)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.tight_layout()
        fig.savefig(prefix + "_layout.png", dpi=110)
        plt.close(fig)
    print("wrote", ", ".join(p for p in (prefix + "_maps.png", prefix + "_objective.png",
                                           prefix + "_layout.png") if os.path.exists(p)))


if __name__ == "__main__":
    main()
