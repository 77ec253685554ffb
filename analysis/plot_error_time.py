#!/usr/bin/env python3
"""Error against run time of inverse-design searches, from the trial logs that
`bench_gradient --recovery --csv FILE` writes (one row per trial: target, space, algorithm,
start, eval, elapsed, objective, verified, and origin, the start 0 of an edges search; logs
written before the origin column existed read as origin "uniform").

For every target one panel: for each search (space, algorithm and origin) the best objective
so far against wall time, counting only verified trials (K from the full path, as
`veinmorph run` gives it) as the line, and every trial as faint dots. With --table, a
Markdown table of the best verified objective by given wall times is printed as well,
with the first time a verified trial reached 5 %. With --cpu the time axis is the row's CPU
seconds (the `cpu` column of logs written with it: all threads, start stages included) instead
of wall time; the rows of a --start library stage (origin library:NAME, start -1) then count
for the search that follows them.

A log given as TRIALS.csv:TAG (for example an earlier run under other settings) has TAG
added to its searches' names and is drawn dashed.

usage: plot_error_time.py TRIALS.csv[:TAG] [MORE.csv[:TAG] ...] [-o OUT.png] [--dpi N]
                          [--table] [--at 15,30,60,120] [--targets A,B,...] [--cpu]
"""
import argparse
import csv
import math
import os
import sys

import numpy as np


def read_rows(paths):
    """Rows of every log; a log given as PATH:TAG has TAG added to its searches' names."""
    need = {"target", "space", "algorithm", "elapsed", "objective", "verified"}
    rows = []
    for arg in paths:
        path, tag = arg, ""
        if ":" in arg and not os.path.exists(arg):
            path, tag = arg.rsplit(":", 1)
        try:
            with open(path, newline="") as f:
                # A log still being written may end in a partial row: keep complete rows only.
                part = [r for r in csv.DictReader(f) if None not in r.values()]
        except OSError as e:
            sys.exit(f"plot_error_time.py: {path}: {e.strerror}")
        if not part or not need <= set(part[0]):
            sys.exit(f"plot_error_time.py: {path}: not a bench_gradient trial log (columns "
                     f"{', '.join(sorted(need))})")
        for r in part:
            r.setdefault("origin", "uniform")
            r["tag"] = tag
        # A library stage's rows belong to the search of their target that follows them.
        for i, r in enumerate(part):
            if r["origin"].startswith("library:"):
                nxt = next((q["origin"] for q in part[i + 1:] if q["target"] == r["target"]
                            and not q["origin"].startswith("library:")), r["origin"])
                r["origin"] = nxt
        rows += part
    return rows


def search_name(key):
    space, alg, origin, tag = key
    name = f"{space} {alg} from {origin}" if space == "edges" else f"{space} {alg}"
    return f"{name} ({tag})" if tag else name


def best_verified(rows, clock="elapsed"):
    """Times (sorted), every trial's objective, and the best verified objective so far."""
    t = np.array([float(r[clock]) for r in rows])
    y = np.array([float(r["objective"]) for r in rows])
    v = np.array([int(r["verified"]) for r in rows]) == 1
    order = np.argsort(t, kind="stable")
    t, y, v = t[order], y[order], v[order]
    y = np.where(np.isfinite(y) & (y < 1e5), y, np.nan)
    best = np.fmin.accumulate(np.where(v, np.nan_to_num(y, nan=np.inf), np.inf))
    return t, y, best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("csv", nargs="+",
                    help="trial logs of bench_gradient --recovery --csv, each PATH or PATH:TAG")
    ap.add_argument("-o", "--output", default="error_time.png", help="figure file (PNG)")
    ap.add_argument("--dpi", type=int, default=120)
    ap.add_argument("--table", action="store_true",
                    help="print the best verified objective by the --at wall times")
    ap.add_argument("--at", default="15,30,60,120",
                    help="wall times of the table (s); a cell past a search's end is empty")
    ap.add_argument("--cpu", action="store_true",
                    help="CPU seconds of the row (the logs' cpu column) instead of wall time")
    ap.add_argument("--targets", help="comma-separated target labels to keep, in panel order "
                    "(default: every target, in the order of the logs)")
    a = ap.parse_args(argv)
    try:
        at = [float(s) for s in a.at.split(",")]
    except ValueError:
        sys.exit(f"plot_error_time.py: --at {a.at}: not a list of seconds")
    rows = read_rows(a.csv)
    clock = "cpu" if a.cpu else "elapsed"
    if a.cpu and not all(r.get("cpu") not in (None, "") for r in rows):
        sys.exit("plot_error_time.py: --cpu: a log without the cpu column")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    targets = list(dict.fromkeys(r["target"] for r in rows))
    if a.targets:
        keep = a.targets.split(",")
        missing = [t for t in keep if t not in targets]
        if missing:
            sys.exit(f"plot_error_time.py: --targets: not in the logs: {', '.join(missing)} "
                     f"(the logs have: {', '.join(targets)})")
        targets = keep
    ncol = min(len(targets), 2)
    nrow = math.ceil(len(targets) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 4.6 * nrow), squeeze=False)
    table = []
    colours = {}
    for ax, tgt in zip(axes.flat, targets):
        sel = [r for r in rows if r["target"] == tgt]
        keyof = lambda r: (r["space"], r["algorithm"], r["origin"], r["tag"])
        for key in dict.fromkeys(keyof(r) for r in sel):
            rr = [r for r in sel if keyof(r) == key]
            t, y, best = best_verified(rr, clock)
            # one colour per space and algorithm, so that a tagged (earlier) run of the same
            # search sits beside it dashed
            colour = colours.setdefault(key[:2], f"C{len(colours) % 10}")
            line, = ax.step(t, np.where(np.isfinite(best), best, np.nan), where="post",
                            label=search_name(key), ls="--" if key[3] else "-", color=colour)
            ax.plot(t, y, ".", ms=2, alpha=0.3, color=line.get_color())
            cells = []
            for s in at:
                k = np.searchsorted(t, s, side="right")
                # past the search's last trial: no figure (it had stopped)
                cells.append(np.nan if len(t) == 0 or s > t[-1] + 5
                             else best[k - 1] if k > 0 else np.inf)
            hit = np.flatnonzero(best <= 0.05)
            table.append((tgt, search_name(key), cells, best[-1] if len(best) else np.inf,
                          t[-1] if len(t) else 0.0, len(rr),
                          t[hit[0]] if len(hit) else np.nan))
        ax.axhline(0.05, color="0.5", lw=0.8, ls="--")
        ax.set_yscale("log")
        ax.set_xlabel("CPU time, all threads (s)" if a.cpu else "wall time (s)")
        ax.set_ylabel("objective (relative L2 error of K)")
        ax.set_title(tgt)
        ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(targets):]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(a.output, dpi=a.dpi)
    print("wrote", a.output)
    if a.table:
        fmt = lambda x: f"{x:.3f}" if np.isfinite(x) else ("" if np.isnan(x) else "-")
        unit = " CPU" if a.cpu else ""
        print("| target | search | " + " | ".join(f"by {s:g}{unit} s" for s in at)
              + f" | end ({unit.strip() or 'wall'} s) | trials | first <= 5 % |")
        print("|---|---|" + "---|" * len(at) + "---|---|---|")
        for tgt, name, cells, last, tend, n, first in table:
            print(f"| {tgt} | {name} | " + " | ".join(fmt(c) for c in cells)
                  + f" | {fmt(last)} ({tend:.0f}) | {n} | "
                  + (f"{first:.0f} s" if np.isfinite(first) else "never") + " |")


if __name__ == "__main__":
    main()
