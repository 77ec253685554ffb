#!/usr/bin/python3
"""Every figure of the paper's set from one sweep file (cases uniform_a..c, fork_a..e,
leaf_a..d, loop_a..d, or whichever it holds), into one folder:

  design_all              the vein layouts, one small panel per case
  regression_families     slope / intercept / r against time, a column per family
  regression_<family>     the same, one family per figure
  shapes_<case>           3D shapes at --times, front and side views
  maps_<case>             w and K maps on the flat sheet at --times
  correlation_<case>      K against w at --corr-time with the stored fit
  <case>.gif              (with --gif) the shapes over time

A figure that cannot be drawn (a case without shapes, say) is reported and skipped; the
exit status is 1 when any was skipped, 0 otherwise.  Also accepts a single run file.

  plot_all.py SWEEP.h5 [--out results/figures] [--times 5 10 25 50] [--corr-time 25]
"""
import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vmresult as vr  # noqa: E402

vr.use_agg()
import plot_shapes  # noqa: E402
import plot_maps  # noqa: E402
import plot_correlation  # noqa: E402
import plot_regression  # noqa: E402
import plot_design  # noqa: E402
import animate  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("result", help="sweep file (or one run file)")
    ap.add_argument("--out", default="results/figures", help="folder (default results/figures)")
    ap.add_argument("--cases", nargs="+", help="only these cases")
    ap.add_argument("--times", type=float, nargs="+", help="times of the shape and map figures "
                    "(default 5 10 25 50 when stored)")
    ap.add_argument("--corr-time", type=float, default=25.0, help="time of the correlation "
                    "figures (default 25)")
    ap.add_argument("--dpi", type=float, default=120, help="PNG resolution (default 120)")
    ap.add_argument("--png-only", action="store_true", help="skip the PDFs (faster)")
    ap.add_argument("--gif", action="store_true", help="also a GIF per case (needs python3-pil)")
    ap.add_argument("--strict", action="store_true",
                    help="count a stored fit that differs from the data's as a failure")
    a = ap.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    if a.png_only:
        vr.FORMATS[:] = ["png"]
    t0 = time.time()
    failures, written = [], []

    def attempt(what, fn, *args):
        try:
            res = fn(*args)
            written.extend(res[0] if isinstance(res, tuple) else res)
            return res
        except (vr.ResultError, ValueError, KeyError) as e:
            failures.append("%s: %s" % (what, e))
            sys.stderr.write("plot_all.py: skipped %s: %s\n" % (what, e))
            return None

    try:
        runs = vr.open_runs([a.result], a.cases)
    except vr.ResultError as e:
        vr.fail(str(e))
    if not runs:
        vr.fail("no case in %s%s" % (a.result, " matches --cases" if a.cases else ""))
    out = lambda name: os.path.join(a.out, name)

    attempt("design_all", plot_design.plot_design, runs, out("design_all"), a.dpi)
    with_reg = [r for r in runs if r.regression() is not None]
    if with_reg:
        attempt("regression_families", plot_regression.plot_regression, with_reg,
                out("regression_families"), a.dpi, True)
        for fam, rs in plot_regression.families(with_reg):
            attempt("regression_" + fam, plot_regression.plot_regression, rs,
                    out("regression_" + fam), a.dpi, False,
                    "Regression of K on w over time: %s" % fam)
    for run in runs:
        run.warn_if_partial()
        if not run.has("shape/positions"):
            # A flow-only run: the w maps are all there is to draw.
            if run.has("flow/relative_fluid") and not run.has("shape"):
                attempt("maps_" + run.name, plot_maps.plot_maps, run,
                        a.times or run.default_times("flow/relative_fluid"),
                        out("maps_" + run.name), a.dpi)
            else:
                failures.append("%s: no /shape/positions" % run.name)
            continue
        times = a.times or run.default_times("shape/positions")
        attempt("shapes_" + run.name, plot_shapes.plot_shapes, run, times,
                out("shapes_" + run.name), a.dpi)
        if run.has("shape/gaussian_curvature"):
            attempt("maps_" + run.name, plot_maps.plot_maps, run, times, out("maps_" + run.name),
                    a.dpi)
            res = attempt("correlation_" + run.name, plot_correlation.plot_correlation, run,
                          a.corr_time, out("correlation_" + run.name), a.dpi)
            if res is not None and not res[1] and a.strict:
                failures.append("correlation_%s: stored fit differs from the data's" % run.name)
        if a.gif:
            if not animate.have_pillow():
                failures.append("%s.gif: Pillow (python3-pil) is not installed" % run.name)
            else:
                attempt(run.name + ".gif", animate.animate, run, out(run.name))
    pngs = [p for p in written if p.endswith(".png")]
    print("%d figures (%d files) in %s, %.1f s" % (len(pngs), len(written), a.out,
                                                    time.time() - t0))
    for f in failures:
        print("skipped: " + f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
