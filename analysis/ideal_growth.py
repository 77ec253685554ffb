#!/usr/bin/env python3
"""What the sheet itself can give a preset target, with the growth chosen by hand instead of
by a vein network: for each preset (bowl, saddle, alternating) and amplitude A, a relative
fluid field w in [0, 1] whose rest metric has Gaussian curvature A (or A cos ...) is
prescribed (`[mechanics] fluid_field`, ramped linearly over --steps output times), the
sheet is solved by `veinmorph run`, and the relative L2 error of its K against the preset
is reported with the solve's convergence and self-intersections.

The growth is isotropic: an edge's rest length rho0 + (m/2)(w_j + w_k) discretises the
conformal metric rho0^2 exp(2u) |dx|^2 with exp(u) = 1 + (m/rho0) w, whose curvature is
K = -exp(-2u) Laplacian(u) / rho0^2. The profiles:
  bowl, K = A > 0:     exp(u) = 2a / (1 + A a^2 rho0^2 r^2), a = (1 + m/rho0) / 2 (w = 1 at
                       the centre of the sheet), exact constant curvature;
  saddle, K = -A < 0:  exp(u) = 2a / (1 - A a^2 rho0^2 r^2), a = 1/2 (w = 0 at the centre);
  alternating:         u = A rho0^2 cos(k (x - x_min)) / k^2 + c (linearised: exact only as
                       u -> 0), c so that min u = 0.
Where a profile leaves [0, 1] it is clipped and the row says so: that amplitude needs more
growth than w in [0, 1] gives on this sheet.

usage: ideal_growth.py [--veinmorph build/veinmorph] [--scene S.ini] [--steps 5] [--amplitudes A,B,...]
                       [--presets bowl,saddle,alternating] [--escape] [--workdir DIR]
"""
import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"ideal_growth.py: {' '.join(cmd)}: exit {p.returncode}: "
                 f"{p.stderr.strip()[-400:]}")


def profile(preset, A, x, y, rho0, m, periods):
    """w at every node and the fraction of nodes clipped into [0, 1]."""
    cx, cy = 0.5 * (x.min() + x.max()), 0.5 * (y.min() + y.max())
    r2 = (x - cx) ** 2 + (y - cy) ** 2
    if preset == "bowl":
        a = 0.5 * (1 + m / rho0)
        eu = 2 * a / (1 + A * a * a * rho0 ** 2 * r2)
    elif preset == "saddle":
        a = 0.5
        den = 1 - A * a * a * rho0 ** 2 * r2
        eu = np.where(den > 0, 2 * a / np.where(den > 0, den, 1), np.inf)
    else:
        k = 2 * np.pi * periods / (x.max() - x.min())
        u = A * rho0 ** 2 * np.cos(k * (x - x.min())) / k ** 2
        eu = np.exp(u - u.min())
    w = (eu - 1) * rho0 / m
    clipped = np.mean((w < -1e-12) | (w > 1 + 1e-12))
    return np.clip(w, 0.0, 1.0), clipped


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--veinmorph", default="build/veinmorph")
    ap.add_argument("--scene", default="experiments/default.ini",
                    help="the scene (mesh and mechanics; its design is not used)")
    ap.add_argument("--steps", type=int, default=5, help="output times of the ramp")
    ap.add_argument("--amplitudes", default="1e-4,3e-4,1e-3,3e-3,1e-2")
    ap.add_argument("--presets", default="bowl,saddle,alternating")
    ap.add_argument("--periods", type=float, default=1.5, help="of the alternating preset")
    ap.add_argument("--rho0", type=float, default=1.0, help="the scene's mechanics.rho0")
    ap.add_argument("--m", type=float, default=1.0, help="the scene's mechanics.m")
    ap.add_argument("--escape", action="store_true",
                    help="mechanics.escape = true: leave saddles along their negative mode")
    ap.add_argument("--workdir", help="keep the fields and result files here")
    a = ap.parse_args(argv)
    import h5py

    amps = [float(s) for s in a.amplitudes.split(",")]
    presets = a.presets.split(",")
    for p in presets:
        if p not in ("bowl", "saddle", "alternating"):
            sys.exit(f"ideal_growth.py: --presets: unknown preset '{p}'")
    work = a.workdir or tempfile.mkdtemp(prefix="ideal_growth_")
    os.makedirs(work, exist_ok=True)
    mesh_h5 = os.path.join(work, "mesh.h5")
    run([a.veinmorph, "run", a.scene, "--set", "mechanics.enabled=false", "--set",
         "flow.t_end=1", "--set", "analysis.tau_fit=false", "-q", "-o", mesh_h5])
    with h5py.File(mesh_h5, "r") as f:
        xy = f["/mesh/xy"][...]
        interior = f["/mesh/boundary"][...] == 0
    x, y = xy[:, 0], xy[:, 1]
    sets = [f"mechanics.rho0={a.rho0:.17g}", f"mechanics.m={a.m:.17g}",
            f"mechanics.escape={'true' if a.escape else 'false'}"]
    print(f"Prescribed ideal growth, {len(x)} nodes, ramp over {a.steps} output times, "
          f"rho0 = {a.rho0:g}, m = {a.m:g}, escape {'on' if a.escape else 'off'}")
    print("| preset | amplitude | w range | nodes clipped | error | best-fit amplitude of K | "
          "converged | self-intersections |")
    print("|---|---|---|---|---|---|---|---|")
    for p in presets:
        for A in amps:
            w, clipped = profile(p, A, x, y, a.rho0, a.m, a.periods)
            csv = os.path.join(work, f"{p}_{A:.0e}.csv")
            with open(csv, "w") as f:
                for j in range(a.steps + 1):
                    f.write(",".join(f"{v:.17g}" for v in w * j / a.steps) + "\n")
            out = os.path.join(work, f"{p}_{A:.0e}.h5")
            cmd = [a.veinmorph, "run", a.scene, "-q", "-o", out, "--set", "mechanics.enabled=true",
                   "--set", f"mechanics.fluid_field={csv}", "--set", f"flow.t_end={a.steps}",
                   "--set", "flow.output_every=1"]
            for s in sets:
                cmd += ["--set", s]
            run(cmd)
            with h5py.File(out, "r") as f:
                K = f["/shape/gaussian_curvature"][-1]
                conv = int(f["/shape/converged"][-1])
                selfx = int(f["/shape/self_intersections"][-1]) \
                    if "/shape/self_intersections" in f else -1
            if p == "alternating":
                k = 2 * np.pi * a.periods / (x.max() - x.min())
                phi = np.cos(k * (x - x.min()))
            else:
                phi = np.ones_like(x) * (1 if p == "bowl" else -1)
            Ks, Ki, ph = A * phi[interior], K[interior], phi[interior]
            err = np.linalg.norm(Ki - Ks) / np.linalg.norm(Ks)
            dot = float(Ki @ ph)
            fit = f"{Ki @ Ki / dot:.2e}" if dot > 0 else "-"
            print(f"| {p} | {A:.0e} | {w.min():.3f} .. {w.max():.3f} | {100 * clipped:.0f} % | "
                  f"{err:.3f} | {fit} | {'yes' if conv else 'no'} | {selfx} |", flush=True)


if __name__ == "__main__":
    main()
