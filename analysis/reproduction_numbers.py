#!/usr/bin/python3
"""The figures REPRODUCTION.md quotes, from a sweep of the paper's runs (paper.h5):
the /summary table as markdown, and per case the measures behind each claim: signs of
slope and intercept over the regression window, r at chosen times, the largest shape jumps
between consecutive output times (rigid motion removed), and the |K|-weighted mean x of
the interior nodes over time (how curvature moves from the source side).

usage: /usr/bin/python3 analysis/reproduction_numbers.py paper.h5
"""
import sys

import numpy as np

import vmresult  # noqa: F401  (shares the reader's path set-up and h5py import)
import h5py


def rigid_residual(a, b):
    """Largest node displacement between shapes a and b after the best rotation."""
    A = a - a.mean(0)
    B = b - b.mean(0)
    U, _, Vt = np.linalg.svd(A.T @ B)
    d = np.sign(np.linalg.det(U @ Vt))
    R = U @ np.diag([1.0, 1.0, d]) @ Vt
    return np.max(np.linalg.norm(A @ R - B, axis=1))


def main():
    if len(sys.argv) != 2 or sys.argv[1] in ("-h", "--help"):
        print(__doc__.strip())
        return 0 if len(sys.argv) == 2 else 2
    f = h5py.File(sys.argv[1], "r")
    s = f["summary"]
    names = [n.decode() for n in s["name"][:]]
    print("| case | tau | peak r | at t | slope there | intercept there | max \\|K\\| | max out-of-plane extent |")
    print("|---|---|---|---|---|---|---|---|")
    for j, n in enumerate(names):
        print("| %s | %.2f | %.3f | %g | %.4f | %.4f | %.4f | %.2f |" % (
            n, s["tau"][j], s["peak_r"][j], s["peak_r_time"][j], s["peak_slope"][j],
            s["peak_intercept"][j], s["max_abs_K"][j], s["max_extent"][j]))
    print("\nconverged: %d of %d shapes" % (
        sum(int(f[n]["shape/converged"][:].sum()) for n in names),
        sum(len(f[n]["shape/converged"]) for n in names)))
    # The stability test of every converged shape (/shape/stable; files before it lack it).
    if all("shape/stable" in f[n] for n in names):
        unstable = ["%s t = %s" % (n, ", ".join("%g" % t for t in
                                                 f[n]["flow/time"][:][f[n]["shape/stable"][:] == 0]))
                    for n in names if (f[n]["shape/stable"][:] == 0).any()]
        print("stable: %d of %d shapes%s" % (
            sum(int((f[n]["shape/stable"][:] == 1).sum()) for n in names),
            sum(len(f[n]["shape/stable"]) for n in names),
            "; unstable: " + "; ".join(unstable) if unstable else ""))
    print()
    for n in names:
        g = f[n]
        t = g["regression/time"][:]
        sl = g["regression/slope"][:]
        ic = g["regression/intercept"][:]
        r = g["regression/r"][:]

        def at(x, tt):
            k = np.argmin(np.abs(t - tt))
            return x[k]

        print("%-10s slope>0 %.2f  intercept<0 %.2f  slope max %.4f at t=%g  intercept min %.4f at t=%g"
              % (n, np.mean(sl > 0), np.mean(ic < 0), sl.max(), t[sl.argmax()], ic.min(),
                 t[ic.argmin()]))
        print("           r at t=1,5,10,25,50: %s   median |slope| %.4f  median r %.3f"
              % (" ".join("%.2f" % at(r, tt) for tt in (1, 5, 10, 25, 50)),
                 np.median(np.abs(sl)), np.median(r)))
        X = g["shape/positions"]
        E = g["shape/energy"][:]
        T = min(len(E), 101)
        jumps = np.array([rigid_residual(X[j - 1], X[j]) for j in range(1, T)])
        tj = np.arange(1, T)
        late = tj >= 5
        med = np.median(jumps[late])
        big = tj[late][jumps[late] > 4 * med]
        print("           shape jumps (t>=5) > 4x median %.3f at t = %s, sizes %s, energy change %s"
              % (med, big.tolist(), [round(float(jumps[k - 1]), 2) for k in big],
                 [round(float(E[k] - E[k - 1]), 4) for k in big]))
        K = g["shape/gaussian_curvature"]
        xy = g["mesh/xy"][:]
        cx = []
        for tt in (2, 5, 10, 25, 50, 100):
            if tt < len(E):
                k = np.abs(K[tt])
                cx.append("%g:%.1f" % (tt, (k * xy[:, 0]).sum() / max(k.sum(), 1e-300)))
        print("           |K|-weighted mean x (t:x): %s" % " ".join(cx))
    return 0


if __name__ == "__main__":
    sys.exit(main())
