#!/usr/bin/python3
"""Scatter of Gaussian curvature K against relative fluid content w over the interior
nodes (/mesh/boundary == 0) at one output time, with the fitted line K = slope w +
intercept; its equation and Pearson r are in the legend.

The line drawn is the one stored in /regression at that time.  The script also fits the
plotted points itself and compares: on a mismatch it prints a warning on stderr (and with
--strict exits with status 3), so a figure never shows a fit that is not the data's.  When
the time lies outside the regression window, the line is the script's own fit, labelled so.
A line 'fit t=... stored ... computed ... match' goes to stdout.

  plot_correlation.py RESULT.h5 OUT_PREFIX [--case loop_c] [--time 25] [--strict]
writes OUT_PREFIX.png and OUT_PREFIX.pdf.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vmresult as vr  # noqa: E402

vr.use_agg()
import numpy as np  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

# Stored and recomputed fits use the same formula on the same float64 data; they differ
# only by summation order, far below this.
RTOL = 1e-6


def close(a, b, scale):
    if not (np.isfinite(a) and np.isfinite(b)):
        return np.isnan(a) and np.isnan(b)
    return abs(a - b) <= RTOL * max(abs(a), abs(b), scale)


def stored_fit(run, t):
    reg = run.regression()
    if reg is None or len(reg["time"]) == 0:
        return None
    k = int(np.argmin(np.abs(reg["time"] - t)))
    if abs(reg["time"][k] - t) > 1e-9 * max(1.0, abs(t)):
        return None
    return reg["slope"][k], reg["intercept"][k], reg["r"][k]


def check_fit(run, j):
    """(w, K, stored or None, computed, matches) at output index j."""
    w = run.relative_fluid(j)[run.interior]
    K = run.curvature(j)[run.interior]
    comp = vr.fit_line(w, K)
    st = stored_fit(run, run.times[j])
    ok = True
    if st is not None:
        # Absolute floors in each quantity's own scale, for fits near zero.
        sK, sw = (float(K.std()), float(w.std())) if K.size else (0.0, 0.0)
        ok = (close(st[0], comp[0], 1e-9 * sK / sw if sw > 0 else 0.0) and
              close(st[1], comp[1], 1e-9 * float(np.abs(K).max(initial=0.0))) and
              close(st[2], comp[2], 1e-9))
    return w, K, st, comp, ok


def plot_correlation(run, t, prefix, dpi=120, ax=None):
    j = run.time_index(t, "shape/gaussian_curvature")
    w, K, st, comp, ok = check_fit(run, j)
    tj = run.times[j]
    if not ok:
        sys.stderr.write("warning: %s%s t = %g: stored fit (slope %.6g, intercept %.6g, r %.6g) "
                         "differs from the fit of the plotted points (slope %.6g, intercept "
                         "%.6g, r %.6g)\n" % (run.path, run.group, tj, *st, *comp))
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(5.2, 4.2), constrained_layout=True)
    ax.scatter(w, K, s=7, alpha=0.55, color="C0", edgecolors="none", label="interior nodes",
               rasterized=True)
    slope, icpt, r = st if st is not None else comp
    if np.isfinite(slope):
        xs = np.array([w.min(), w.max()])
        src = "" if st is not None else " (own fit: t outside /regression)"
        ax.plot(xs, slope * xs + icpt, color="C3", lw=1.8,
                label="K = %.3g w %s %.3g, r = %.3f%s" % (slope, "+" if icpt >= 0 else "\u2212",
                                                        abs(icpt), r, src))
    ax.axhline(0, color="0.6", lw=0.6, zorder=0)
    ax.set_xlabel("relative fluid content w")
    ax.set_ylabel("Gaussian curvature K")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))
    ax.legend(loc="best", fontsize=8, frameon=True)
    ax.set_title("%s, t = %g" % (run.name, tj), fontsize=10)
    print("fit t=%g stored %s computed slope=%.9g intercept=%.9g r=%.9g %s" % (
        tj, "none" if st is None else "slope=%.9g intercept=%.9g r=%.9g" % st, *comp,
        "match" if ok else "MISMATCH"))
    out = []
    if own:
        out = vr.save(fig, prefix, dpi)
        plt.close(fig)
    return out, ok


def main(argv=None):
    ap = vr.figure_parser(__doc__, "case group of a sweep file, e.g. loop_c")
    ap.add_argument("--time", type=float, default=25.0, help="output time (default 25)")
    ap.add_argument("--strict", action="store_true",
                    help="exit with status 3 when the stored fit differs from the data's")
    a = ap.parse_args(argv)
    try:
        run = vr.open_run(a.result, a.case)
        run.warn_if_partial()
        out, ok = plot_correlation(run, a.time, a.prefix, a.dpi)
        for p in out:
            print(p)
    except vr.ResultError as e:
        vr.fail(str(e))
    return 3 if (a.strict and not ok) else 0


if __name__ == "__main__":
    sys.exit(main())
