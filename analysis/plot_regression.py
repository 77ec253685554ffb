#!/usr/bin/python3
"""The regression of K on w against time: slope, intercept and Pearson r in three panels
(stacked, sharing the time axis), one line per case, from /regression of each run.

Inputs are a sweep file (its case groups) or several run files (one case each, named
after the file).  --family fork keeps cases whose name starts with 'fork'; --cases picks
by name; --all-families draws one column of panels per family (uniform, fork, leaf,
loop, ...) in one figure, rows sharing their y range so families compare.

  plot_regression.py SWEEP.h5 OUT_PREFIX [--family fork | --all-families]
  plot_regression.py a.h5 b.h5 c.h5 OUT_PREFIX
writes OUT_PREFIX.png and OUT_PREFIX.pdf.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vmresult as vr  # noqa: E402

vr.use_agg()
import numpy as np  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

ROWS = (("slope", "slope"), ("intercept", "intercept"), ("r", "r"))
def families(runs):
    fams = sorted({vr.family_of(r.name) for r in runs}, key=vr.case_key)
    return [(f, [r for r in runs if vr.family_of(r.name) == f]) for f in fams]


def plot_regression(runs, prefix, dpi=120, all_families=False, title=None):
    with_reg = [r for r in runs if r.regression() is not None and len(r.regression()["time"])]
    skipped = [r.name for r in runs if r not in with_reg]
    if skipped:
        sys.stderr.write("note: no /regression in %s (skipped)\n" % ", ".join(skipped))
    if not with_reg:
        raise vr.ResultError("no case with a /regression series among %s"
                             % ", ".join(r.name for r in runs))
    groups = families(with_reg) if all_families else [(None, with_reg)]
    nc = len(groups)
    fig, axes = plt.subplots(3, nc, figsize=(4.2 * nc + 0.6, 7.0), sharex="col",
                             sharey="row", squeeze=False, constrained_layout=True)
    for c, (fam, rs) in enumerate(groups):
        cmap = plt.get_cmap("viridis" if len(rs) > 10 else "tab10")
        for i, run in enumerate(rs):
            reg = run.regression()
            col = cmap(i / max(1, len(rs) - 1)) if len(rs) > 10 else cmap(i % 10)
            for r, (key, _) in enumerate(ROWS):
                axes[r, c].plot(reg["time"], reg[key], color=col, lw=1.4, label=run.name)
        for r, (_, label) in enumerate(ROWS):
            ax = axes[r, c]
            ax.axhline(0, color="0.7", lw=0.6, zorder=0)
            if c == 0:
                ax.set_ylabel(label)
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))
            ax.grid(alpha=0.25)
        axes[2, c].set_xlabel("time t")
        axes[0, c].legend(fontsize=7, ncol=2 if len(rs) > 5 else 1, loc="best")
        if fam is not None:
            axes[0, c].set_title(fam, fontsize=10)
    fig.suptitle(title or "Regression of K on w over time", fontsize=11)
    out = vr.save(fig, prefix, dpi)
    plt.close(fig)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("inputs", nargs="+", help="result files (a sweep, or several runs), then "
                    "the output prefix (writes PREFIX.png and PREFIX.pdf)")
    ap.add_argument("--family", help="only cases whose name starts with this (e.g. fork)")
    ap.add_argument("--cases", nargs="+", help="only these cases")
    ap.add_argument("--all-families", action="store_true",
                    help="one column of panels per family")
    ap.add_argument("--title", help="figure title")
    ap.add_argument("--dpi", type=float, default=120)
    a = ap.parse_args(argv)
    if len(a.inputs) < 2:
        ap.error("give at least one result file and an output prefix")
    files, prefix = a.inputs[:-1], a.inputs[-1]
    if prefix.endswith(".h5"):
        ap.error("the last argument is the output prefix, not a result file (%s)" % prefix)
    try:
        runs = vr.open_runs(files, a.cases, a.family)
        if not runs:
            vr.fail("no case matches (family %s, cases %s) in %s"
                    % (a.family, a.cases, " ".join(files)))
        title = a.title or ("Regression of K on w over time%s"
                            % (": " + a.family if a.family else ""))
        for p in plot_regression(runs, prefix, a.dpi, a.all_families, title):
            print(p)
    except vr.ResultError as e:
        vr.fail(str(e))
    return 0


if __name__ == "__main__":
    sys.exit(main())
