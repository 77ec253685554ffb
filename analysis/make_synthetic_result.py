#!/usr/bin/python3
"""Writes a synthetic veinmorph result file with the exact layout of docs/file-format.md
("Result files (HDF5)"), for developing and testing the figure scripts without the solver.

Nothing here is physics: the fluid w_i(t) = 1 - exp(-t / tau_i) fills each node with a
delay that grows with its resistance-weighted distance from the source; the shape is the
flat sheet, grown by the mean fluid, with an out-of-plane bowl (fork), saddle (leaf),
ripple (loop) or near-flat (uniform) whose amplitude rises then decays; K is the angle
deficit of that shape and the regression is the least-squares fit of K on w over interior
nodes, so every stored number is consistent with the others, as in a real run.

  make_synthetic_result.py OUT.h5                       one run (fork_c) at the root
  make_synthetic_result.py --sweep OUT.h5               a sweep of the paper's 16 cases
  make_synthetic_result.py OUT.h5 --sweep --cases fork_a leaf_b
  make_synthetic_result.py OUT.h5 --fold-through 10 11   shapes at t = 10, 11 pass through
                                                          themselves
  make_synthetic_result.py OUT.h5 --flow-only            no /shape, no /regression

The bowls, saddles and ripples are graphs z = f(x, y) and cannot cross themselves:
/shape/self_intersections is 0 there. With --fold-through, the shape at those times is
instead folded so that its upper half passes through the lower half (rows k >= 1 reflected
under the rest and tilted through it), and /shape/self_intersections holds the crossings
counted by vmresult.crossing_faces. (/shape/min_gap is not written: nothing here needs it.)
"""
import argparse
import heapq
import sys

import os

import numpy as np
import h5py

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vmresult as vr  # noqa: E402

ALL_CASES = (["uniform_" + c for c in "abc"] + ["fork_" + c for c in "abcde"] +
             ["leaf_" + c for c in "abcd"] + ["loop_" + c for c in "abcd"])


# -- mesh (same numbering and orientation as src/model/mesh.c) ----------------------------
def make_mesh(M=37, H=16):
    lattice, xy = [], []
    for k in range(-H, H + 1):
        for i in range(M - abs(k)):
            lattice.append((k, i))
            xy.append((i + 0.5 * abs(k), k * np.sqrt(3) / 2))
    lattice = np.array(lattice, np.int32)
    xy = np.array(xy)
    index = {tuple(l): v for v, l in enumerate(lattice.tolist())}
    nbrs = [[] for _ in xy]
    for v, (x, y) in enumerate(xy):
        k, i = lattice[v]
        for dk in (-1, 0, 1):
            for di in (-1, 0, 1):
                u = index.get((k + dk, i + di))
                if u is not None and u != v and abs(np.hypot(*(xy[u] - xy[v])) - 1) < 1e-9:
                    nbrs[v].append(u)
    nbrs = [sorted(n) for n in nbrs]
    edges = np.array(sorted({(min(a, b), max(a, b)) for a in range(len(xy)) for b in nbrs[a]}),
                     np.int32)
    eset = {tuple(e) for e in edges.tolist()}
    faces = []
    for a in range(len(xy)):
        for p, b in enumerate(nbrs[a]):
            if b <= a:
                continue
            for c in nbrs[a][p + 1:]:
                if (min(b, c), max(b, c)) not in eset:
                    continue
                pa, pb, pc = xy[a], xy[b], xy[c]
                cross = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0])
                faces.append((a, b, c) if cross > 0 else (a, c, b))
    faces = np.array(faces, np.int32)
    boundary = np.array([len(n) < 6 for n in nbrs], np.uint8)
    return dict(xy=xy, lattice=lattice, edges=edges, faces=faces, boundary=boundary,
                source=index[(0, 0)], index=index, M=M, H=H)


# -- designs (docs/model.md §3, the suggested lettered cases) -----------------------------
def design_major(mesh, name):
    fam, letter = name.split("_")
    M, H, idx = mesh["M"], mesh["H"], mesh["index"]
    major = set()

    def add_path(nodes):
        for a, b in zip(nodes, nodes[1:]):
            if a is not None and b is not None:
                major.add((min(a, b), max(a, b)))

    def row(k):
        add_path([idx.get((k, i)) for i in range(M - abs(k))])

    def leaf(s):
        row(0)
        for i in range(s, M, s):
            add_path([idx.get((k, i)) for k in range(0, H + 1)])
            add_path([idx.get((-k, i)) for k in range(0, H + 1)])

    rows_every = lambda n: [k for k in range(-H, H + 1) if k % n == 0]
    if fam == "fork":
        add_path([idx[(k, 0)] for k in range(-H, H + 1)])
        rows = {"a": rows_every(2), "b": rows_every(4), "c": [0, 8, -8, 16, -16],
                "d": [4, -4, 12, -12], "e": [8, -8]}[letter]
        for k in rows:
            row(k)
    elif fam == "leaf":
        leaf({"a": 2, "b": 4, "c": 8, "d": 12}[letter])
    elif fam == "loop":
        s, rows = {"a": (4, rows_every(4)), "b": (6, [6, -6, 12, -12]), "c": (12, [8, -8]),
                   "d": (18, [8, -8, 16, -16])}[letter]
        leaf(s)
        for k in rows:
            row(k)
    eindex = {tuple(e): j for j, e in enumerate(mesh["edges"].tolist())}
    out = np.zeros(len(mesh["edges"]), np.uint8)
    for e in major:
        out[eindex[e]] = 1
    return out


def resistances(mesh, name, R0=0.2, ratio=1000.0):
    fam, letter = name.split("_")
    E = len(mesh["edges"])
    major = design_major(mesh, name) if fam != "uniform" else np.zeros(E, np.uint8)
    if fam == "uniform":
        R = {"a": 0.05, "b": 0.1, "c": 0.2}[letter]
        return np.full(E, R), major, dict(R0=R, ratio=ratio, R_min=R, R_maj=R)
    n_maj = int(major.sum())
    n_min = E - n_maj
    R_min = R0 * (n_maj * np.sqrt(ratio) + n_min) ** 2 / E ** 2
    R_maj = R_min / ratio
    R = np.where(major == 1, R_maj, R_min)
    return R, major, dict(R0=R0, ratio=ratio, R_min=R_min, R_maj=R_maj)


def resistance_distance(mesh, R):
    """Dijkstra distance from the source with edge weights R (a cheap stand-in for when
    the fluid arrives)."""
    N = len(mesh["xy"])
    adj = [[] for _ in range(N)]
    for (a, b), r in zip(mesh["edges"].tolist(), R):
        adj[a].append((b, r))
        adj[b].append((a, r))
    d = np.full(N, np.inf)
    d[mesh["source"]] = 0.0
    heap = [(0.0, mesh["source"])]
    while heap:
        dv, v = heapq.heappop(heap)
        if dv > d[v]:
            continue
        for u, r in adj[v]:
            if dv + r < d[u]:
                d[u] = dv + r
                heapq.heappush(heap, (d[u], u))
    return d


# -- geometry ---------------------------------------------------------------------------------
def angle_deficit_curvature(pos, faces, boundary):
    """K_i = (2 pi - sum of face angles at i) / (one third of the incident faces' area);
    0 on boundary nodes (docs/model.md §5)."""
    N = len(pos)
    ang = np.zeros(N)
    area = np.zeros(N)
    P = pos[faces]                                   # F x 3 x 3
    for c in range(3):
        a = P[:, (c + 1) % 3] - P[:, c]
        b = P[:, (c + 2) % 3] - P[:, c]
        cosv = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        np.add.at(ang, faces[:, c], np.arccos(np.clip(cosv, -1, 1)))
    fa = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
    for c in range(3):
        np.add.at(area, faces[:, c], fa / 3)
    K = (2 * np.pi - ang) / area
    K[boundary.astype(bool)] = 0.0
    return K


def fit(w, K):
    wm, Km = w.mean(), K.mean()
    sww, sKK = np.sum((w - wm) ** 2), np.sum((K - Km) ** 2)
    swK = np.sum((w - wm) * (K - Km))
    slope = swK / sww if sww > 0 else np.nan
    return slope, Km - slope * wm, (swK / np.sqrt(sww * sKK) if sww > 0 and sKK > 0 else np.nan)


def fit_tau(t, mean_w):
    from scipy.optimize import curve_fit
    m = t >= 1
    f = lambda t, a, B, tau: a - B * np.exp(-t / tau)
    p, _ = curve_fit(f, t[m], mean_w[m], p0=(1.0, 1.0, 20.0), maxfev=20000)
    resid = np.sqrt(np.mean((f(t[m], *p) - mean_w[m]) ** 2))
    return p[2], p[0], p[1], resid


# -- one case ---------------------------------------------------------------------------------
def fold_through(flat_pos, lattice, j=2, s=0.5):
    """The flat sheet with rows k >= 1 reflected onto y < 0, shifted by 1/4 along x and
    tilted through the lower half along the line midway between rows j and j + 1."""
    pos = flat_pos.copy()
    yL = (j + 0.5) * np.sqrt(3.0) / 2
    up = lattice[:, 0] >= 1
    y = flat_pos[up, 1]
    pos[up, 0] += 0.25
    pos[up, 1] = -y
    pos[up, 2] = s * (yL - y)
    return pos


def write_case(g, mesh, name, t_end, reg_window, seed, fold_times=(), flow_only=False):
    rng = np.random.default_rng(seed)
    fam = name.split("_")[0]
    N = len(mesh["xy"])
    R, major, dattrs = resistances(mesh, name)
    times = np.arange(0.0, t_end + 0.5)
    d = resistance_distance(mesh, R)
    tau_i = 2.0 + 60.0 * d / d.max() + (100.0 if fam == "uniform" else 0.0) * R.mean()
    w = 1.0 - np.exp(-times[:, None] / tau_i[None, :])                     # T x N
    xy = mesh["xy"]
    xc = xy - xy.mean(axis=0)
    L = np.abs(xc).max()
    X, Y = xc[:, 0] / L, xc[:, 1] / L
    amp_max = {"uniform": 0.3, "fork": 6.0, "leaf": 5.0, "loop": 4.0}[fam] * \
        (1.0 + 0.3 * (ord(name[-1]) - ord("a")))
    t_peak = 12.0
    pos = np.zeros((len(times), N, 3))
    K = np.zeros((len(times), N))
    noise = 1e-3 * rng.standard_normal(N)
    for j, t in enumerate(times):
        grow = 1.0 + w[j].mean()
        amp = amp_max * (t / t_peak) * np.exp(1.0 - t / t_peak)
        if fam == "fork":
            shape = X ** 2 + Y ** 2 if name[-1] in "abc" else X ** 2 - Y ** 2
        elif fam == "leaf":
            shape = Y ** 2 - X ** 2
        elif fam == "loop":
            shape = 0.5 * (X ** 2 + Y ** 2) + 0.15 * np.cos(3 * np.pi * X) * np.cos(2 * np.pi * Y)
        else:
            shape = X ** 2 + Y ** 2
        # A fluid-following term so K correlates with w the way the paper reports.
        z = amp * (shape + 0.4 * (w[j] - w[j].mean())) + noise
        pos[j, :, 0] = grow * xy[:, 0]
        pos[j, :, 1] = grow * xy[:, 1]
        pos[j, :, 2] = grow * z
        if any(abs(t - ft) < 1e-9 for ft in fold_times):
            flat = np.column_stack([xy, np.zeros(N)])
            pos[j] = grow * fold_through(flat, mesh["lattice"])
        K[j] = angle_deficit_curvature(pos[j], mesh["faces"], mesh["boundary"])
    interior = mesh["boundary"] == 0

    m = g.create_group("mesh")
    m.create_dataset("xy", data=xy, dtype="<f8")
    m.create_dataset("lattice", data=mesh["lattice"], dtype="<i4")
    m.create_dataset("edges", data=mesh["edges"], dtype="<i4")
    m.create_dataset("faces", data=mesh["faces"], dtype="<i4")
    m.create_dataset("boundary", data=mesh["boundary"], dtype="u1")
    m.attrs["source"] = np.int64(mesh["source"])
    m.attrs["midline"] = np.int64(mesh["M"])
    m.attrs["half_rows"] = np.int64(mesh["H"])
    dg = g.create_group("design")
    dg.create_dataset("resistance", data=R, dtype="<f8")
    dg.create_dataset("major", data=major, dtype="u1")
    for k, v in dattrs.items():
        dg.attrs[k] = float(v)
    dg.attrs["n_major"] = np.int64(major.sum())
    dg.attrs["cost"] = float(np.sum(1 / np.sqrt(R)))

    fl = g.create_group("flow")
    fl.create_dataset("time", data=times, dtype="<f8")
    fl.create_dataset("relative_fluid", data=w, dtype="<f8")
    fl.create_dataset("fluid", data=2.0 * w, dtype="<f8")
    fl.create_dataset("pressure", data=w, dtype="<f8")
    tau, a, B, resid = fit_tau(times, w.mean(axis=1))
    fl.attrs["tau"], fl.attrs["tau_a"], fl.attrs["tau_B"] = tau, a, B
    fl.attrs["tau_residual"] = resid
    fl.attrs["integrator"] = "synthetic"
    fl.attrs["dt"] = 0.01
    fl.attrs["initial"] = "empty"

    g.attrs["complete"] = np.int64(1)
    g.attrs["version"] = "synthetic"
    g.attrs["h"] = 2 * np.sqrt(2 * 0.093636)
    g.attrs["design.file"] = "designs/%s.ini" % name
    g.attrs["flow.t_end"] = float(t_end)
    g.attrs["mechanics.rho0"] = 1.0
    if flow_only:
        # [mechanics] enabled = false: no /shape and no /regression.
        g.attrs["mechanics.enabled"] = "false"
        return dict(tau=tau, peak_r=np.nan, peak_r_time=np.nan)

    sh = g.create_group("shape")
    T = len(times)
    sh.create_dataset("positions", data=pos, dtype="<f8")
    sh.create_dataset("gaussian_curvature", data=K, dtype="<f8")
    for k in ("energy", "energy_stretch", "energy_bend", "gradient_norm"):
        sh.create_dataset(k, data=np.abs(rng.standard_normal(T)), dtype="<f8")
    sh.create_dataset("iterations", data=np.full(T, 10), dtype="<i4")
    sh.create_dataset("converged", data=np.ones(T), dtype="u1")
    crossings = np.zeros(T, np.int32)
    for j, t in enumerate(times):
        if any(abs(t - ft) < 1e-9 for ft in fold_times):
            crossings[j] = vr.crossing_faces(pos[j], mesh["edges"].astype(np.int64),
                                             mesh["faces"].astype(np.int64))[1]
    sh.create_dataset("self_intersections", data=crossings, dtype="<i4")
    sh.attrs["h"] = 2 * np.sqrt(2 * 0.093636)

    win = (times >= reg_window[0] - 1e-9) & (times <= reg_window[1] + 1e-9)
    fits = np.array([fit(w[j][interior], K[j][interior]) for j in np.nonzero(win)[0]])
    rg = g.create_group("regression")
    rg.create_dataset("time", data=times[win], dtype="<f8")
    rg.create_dataset("slope", data=fits[:, 0], dtype="<f8")
    rg.create_dataset("intercept", data=fits[:, 1], dtype="<f8")
    rg.create_dataset("r", data=fits[:, 2], dtype="<f8")

    ok = np.isfinite(fits[:, 2])
    jp = int(np.argmax(np.where(ok, fits[:, 2], -np.inf)))
    return dict(tau=tau, peak_r=fits[jp, 2], peak_r_time=times[win][jp])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", help="HDF5 file to write (overwritten)")
    ap.add_argument("--sweep", action="store_true", help="write a sweep file: a group per case and /summary")
    ap.add_argument("--cases", nargs="+", default=None,
                    help="case names (default: fork_c for a run; all 16 paper cases for a sweep)")
    ap.add_argument("--t-end", type=float, default=60.0, help="last output time (default 60)")
    ap.add_argument("--midline", type=int, default=37, help="M (default 37: the 949-node mesh)")
    ap.add_argument("--half-rows", type=int, default=16, help="H (default 16)")
    ap.add_argument("--fold-through", type=float, nargs="+", default=(), metavar="T",
                    help="output times whose shape passes through itself (see above)")
    ap.add_argument("--flow-only", action="store_true",
                    help="a flow-only result ([mechanics] enabled = false): no /shape, no "
                    "/regression")
    a = ap.parse_args(argv)
    cases = a.cases or (ALL_CASES if a.sweep else ["fork_c"])
    for c in cases:
        if c not in ALL_CASES:
            ap.error("unknown case %r; known: %s" % (c, " ".join(ALL_CASES)))
    if not a.sweep and len(cases) != 1:
        ap.error("a run file holds one case; use --sweep for several")
    mesh = make_mesh(a.midline, a.half_rows)
    window = (1.0, min(50.0, a.t_end))
    with h5py.File(a.out, "w") as f:
        if not a.sweep:
            write_case(f, mesh, cases[0], a.t_end, window, seed=1, fold_times=a.fold_through,
                       flow_only=a.flow_only)
        else:
            rows = []
            for n, c in enumerate(cases):
                s = write_case(f.create_group(c), mesh, c, a.t_end, window, seed=1 + n,
                               fold_times=a.fold_through, flow_only=a.flow_only)
                rows.append((c.encode(), c.split("_")[0].encode(), s["tau"], s["peak_r"],
                             s["peak_r_time"], 1))
            dt = np.dtype([("case", "S32"), ("family", "S16"), ("tau", "<f8"), ("peak_r", "<f8"),
                           ("peak_r_time", "<f8"), ("complete", "<i4")])
            f.create_dataset("summary", data=np.array(rows, dt))
            f.attrs["complete"] = np.int64(1)
            f.attrs["version"] = "synthetic"
    print("%s: %s, %d node%s, t = 0..%g" % (a.out, "sweep of " + " ".join(cases) if a.sweep
                                           else "run " + cases[0], len(mesh["xy"]),
                                           "s" if len(mesh["xy"]) != 1 else "", a.t_end))
    return 0


if __name__ == "__main__":
    sys.exit(main())
