#!/usr/bin/env python3
"""Error against run time of inverse-design searches, from the trial log that
`bench_gradient --recovery --csv FILE` writes (one row per trial: target, space, algorithm,
start, eval, elapsed, objective, verified).

For every target one panel: for each search (space and algorithm) the best objective so far
against wall time, counting only verified trials (K from the full path, as `veinmorph run`
gives it) as the line, and every trial as faint dots.

usage: plot_error_time.py TRIALS.csv [-o OUT.png] [--dpi N]
"""
import argparse
import csv
import sys

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("csv", help="trial log of bench_gradient --recovery --csv")
    ap.add_argument("-o", "--output", default="error_time.png", help="figure file (PNG)")
    ap.add_argument("--dpi", type=int, default=120)
    a = ap.parse_args(argv)
    try:
        with open(a.csv, newline="") as f:
            # A log still being written may end in a partial row: keep complete rows only.
            rows = [r for r in csv.DictReader(f) if None not in r.values()]
    except OSError as e:
        sys.exit(f"plot_error_time.py: {a.csv}: {e.strerror}")
    need = {"target", "space", "algorithm", "elapsed", "objective", "verified"}
    if not rows or not need <= set(rows[0]):
        sys.exit(f"plot_error_time.py: {a.csv}: not a bench_gradient trial log (columns "
                 f"{', '.join(sorted(need))})")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    targets = list(dict.fromkeys(r["target"] for r in rows))
    fig, axes = plt.subplots(1, len(targets), figsize=(6.2 * len(targets), 4.6), squeeze=False)
    for ax, tgt in zip(axes[0], targets):
        sel = [r for r in rows if r["target"] == tgt]
        for key in dict.fromkeys((r["space"], r["algorithm"]) for r in sel):
            rr = [r for r in sel if (r["space"], r["algorithm"]) == key]
            t = np.array([float(r["elapsed"]) for r in rr])
            y = np.array([float(r["objective"]) for r in rr])
            v = np.array([int(r["verified"]) for r in rr]) == 1
            order = np.argsort(t)
            t, y, v = t[order], y[order], v[order]
            y = np.where(np.isfinite(y) & (y < 1e5), y, np.nan)
            best = np.fmin.accumulate(np.where(v, np.nan_to_num(y, nan=np.inf), np.inf))
            line, = ax.step(t, np.where(np.isfinite(best), best, np.nan), where="post",
                            label=f"{key[0]} {key[1]}")
            ax.plot(t, y, ".", ms=2, alpha=0.3, color=line.get_color())
        ax.axhline(0.05, color="0.5", lw=0.8, ls="--")
        ax.set_yscale("log")
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("objective (relative L2 error of K)")
        ax.set_title(tgt)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.output, dpi=a.dpi)
    print("wrote", a.output)


if __name__ == "__main__":
    main()
