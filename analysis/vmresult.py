"""Reading veinmorph result files (the HDF5 layout of docs/file-format.md, "Result files").

One run sits either at the root of a file (`veinmorph run`) or in a group per case
(`veinmorph sweep`, e.g. /fork_c).  `Run` gives the mesh, the output times, the per-time
fields and the regression series of one such run, reading lazily so that a script that
draws one time of a 100-time run does not load every shape.  The plotting scripts share
this module and a few helpers (argument conventions, saving PNG+PDF, the canonical frame
of a shape) so they stay short and agree with each other.
"""
import os
import sys
import warnings

import numpy as np
import h5py


class ResultError(Exception):
    """A result file that lacks what a figure needs; the message says what and where."""


def _attr(obj, name, default=None):
    """An attribute as a plain Python value (bytes decoded, 1-element arrays unwrapped)."""
    if name not in obj.attrs:
        return default
    v = obj.attrs[name]
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray) and v.size == 1:
        v = v.reshape(()).item()
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, bytes):
        v = v.decode()
    return v


def is_run_group(g):
    """True when group g is laid out like a run (it holds /mesh)."""
    return isinstance(g, h5py.Group) and "mesh" in g and isinstance(g["mesh"], h5py.Group)


FAMILY_ORDER = ("uniform", "fork", "leaf", "loop")


def family_of(name):
    """The design family of a case name: 'fork_c' -> 'fork', 'uniform_a' -> 'uniform'."""
    base = name.strip("/").split("/")[-1]
    return base.split("_")[0] if "_" in base else base


def case_key(name):
    """Sort key: the paper's family order (uniform, fork, leaf, loop), then the name."""
    f = family_of(name)
    return (FAMILY_ORDER.index(f) if f in FAMILY_ORDER else len(FAMILY_ORDER), f, name)


def list_cases(f):
    """Names of the case groups of a sweep file in the paper's order, or [] when the root
    is a run."""
    if is_run_group(f):
        return []
    return sorted((k for k in f.keys() if is_run_group(f[k])), key=case_key)


class Run:
    """One run of a result file: at the root (group "") or at a case group ("/fork_c").

    Arrays come back as numpy arrays; per-time fields are indexed by output index j
    (0-based, into `times`).  Missing optional datasets give None from the `has_*`
    checks' counterparts, and a ResultError (naming the dataset) from the readers."""

    def __init__(self, f, group="", label=None, path=None):
        self.file = f
        self.path = path or f.filename
        group = group.strip("/")
        self.group = "/" + group if group else ""
        g = f[group] if group else f
        if not is_run_group(g):
            cases = list_cases(f)
            hint = (" (it is a sweep file: pick a case with --case, one of %s)" % ", ".join(cases)
                    if cases else "")
            raise ResultError("%s%s: no /mesh group, not a veinmorph result%s"
                              % (self.path, self.group or ":/", hint))
        self.g = g
        self.name = label or (group.split("/")[-1] if group else
                              os.path.splitext(os.path.basename(self.path))[0])
        self.complete = _attr(g, "complete", None)
        if self.complete is None and group:
            self.complete = _attr(f, "complete", None)
        mesh = g["mesh"]
        self.xy = mesh["xy"][...]
        self.faces = mesh["faces"][...].astype(np.int64)
        self.edges = mesh["edges"][...].astype(np.int64)
        self.boundary = mesh["boundary"][...].astype(bool)
        self.lattice = mesh["lattice"][...] if "lattice" in mesh else None
        self.source = int(_attr(mesh, "source", 0))
        self.n_nodes = self.xy.shape[0]
        self.interior = ~self.boundary
        self.times = g["flow/time"][...] if "flow/time" in g else np.zeros(0)
        self.flow_attrs = dict((k, _attr(g["flow"], k)) for k in g["flow"].attrs) \
            if "flow" in g else {}
        self.tau = self.flow_attrs.get("tau")
        # Lengths of /shape/positions are in the unit rho0 is given in; the scene's rho0
        # (root attribute mechanics.rho0, default 1) turns them into multiples of rho0.
        rho0 = _attr(g, "mechanics.rho0", None)
        if rho0 is None and group:
            rho0 = _attr(f, "mechanics.rho0", None)
        try:
            rho0 = float(rho0)
        except (TypeError, ValueError):
            rho0 = 1.0
        self.rho0 = rho0 if np.isfinite(rho0) and rho0 > 0 else 1.0

    # -- what is there ------------------------------------------------------------------
    def has(self, name):
        return name in self.g

    @property
    def n_times(self):
        return len(self.times)

    def _series(self, name):
        if name not in self.g:
            raise ResultError("%s%s: no /%s (was it stored? see [output] store)"
                              % (self.path, self.group, name))
        return self.g[name]

    def n_rows(self, name):
        """Rows written in a per-time dataset (a partial run may hold fewer than times)."""
        return self._series(name).shape[0] if name in self.g else 0

    # -- per-time fields ----------------------------------------------------------------
    def relative_fluid(self, j):
        return self._series("flow/relative_fluid")[j, :]

    def positions(self, j):
        return self._series("shape/positions")[j, :, :]

    def curvature(self, j):
        return self._series("shape/gaussian_curvature")[j, :]

    def stable(self, j):
        """The stability test of output j (/shape/stable: 1 stable, 0 an unstable
        equilibrium, -1 not tested), or None when the file predates that dataset or holds
        no row j."""
        d = "shape/stable"
        if d not in self.g or j >= self.g[d].shape[0]:
            return None
        return int(self.g[d][j])

    def self_intersections(self, j):
        """Self-intersections the run found at output j (/shape/self_intersections), or
        None when the file predates that dataset or holds no row j."""
        d = "shape/self_intersections"
        if d not in self.g or j >= self.g[d].shape[0]:
            return None
        return int(self.g[d][j])

    def converged(self, j):
        if "shape/converged" not in self.g or j >= self.g["shape/converged"].shape[0]:
            return None
        return bool(self.g["shape/converged"][j])

    def time_index(self, t, dataset=None):
        """Index of the output time nearest t; ResultError when t lies outside the run
        or (with `dataset`) beyond the rows that dataset holds."""
        if self.n_times == 0:
            raise ResultError("%s%s: no output times (/flow/time is empty)" % (self.path, self.group))
        if dataset is not None:
            self._series(dataset)  # names the missing dataset, if it is
        n = self.n_times if dataset is None else min(self.n_times, self.n_rows(dataset))
        if n == 0:
            raise ResultError("%s%s: /%s holds no rows" % (self.path, self.group, dataset))
        ts = self.times[:n]
        j = int(np.argmin(np.abs(ts - t)))
        step = np.median(np.diff(ts)) if n > 1 else 1.0
        if abs(ts[j] - t) > 0.5 * step + 1e-9 * max(1.0, abs(t)):
            raise ResultError("%s%s: t = %g is outside the stored times %g .. %g%s"
                              % (self.path, self.group, t, ts[0], ts[-1],
                                 "" if dataset is None else " of /" + dataset))
        return j

    def default_times(self, dataset, k=4):
        """The paper's times 5, 10, 25, 50 when the run holds them, else k spread times."""
        self._series(dataset)
        n = min(self.n_times, self.n_rows(dataset))
        ts = self.times[:n]
        if n == 0:
            raise ResultError("%s%s: /%s holds no rows" % (self.path, self.group, dataset))
        paper = [t for t in (5, 10, 25, 50) if ts[0] <= t <= ts[-1]]
        if len(paper) == 4:
            return paper
        idx = np.unique(np.linspace(min(1, n - 1), n - 1, k).round().astype(int))
        return [float(ts[i]) for i in idx]

    # -- regression ---------------------------------------------------------------------
    def regression(self):
        """dict time, slope, intercept, r (arrays over the regression window), or None."""
        if "regression" not in self.g or "regression/time" not in self.g:
            return None
        r = self.g["regression"]
        out = {k: r[k][...] for k in ("time", "slope", "intercept", "r") if k in r}
        n = min(len(v) for v in out.values())
        return {k: v[:n] for k, v in out.items()}

    # -- design -------------------------------------------------------------------------
    def design(self):
        """dict resistance (E), major (E bool) and the design attributes, or None."""
        if "design/resistance" not in self.g:
            return None
        d = self.g["design"]
        out = {k: _attr(d, k) for k in d.attrs}
        out["resistance"] = d["resistance"][...]
        out["major"] = d["major"][...].astype(bool) if "major" in d else \
            np.zeros(len(out["resistance"]), bool)
        return out

    def warn_if_partial(self):
        if self.complete is not None and int(self.complete) != 1:
            warnings.warn("%s%s holds a partial run (attribute complete = %s)"
                          % (self.path, self.group, self.complete))


def open_file(path):
    try:
        return h5py.File(path, "r")
    except (OSError, IOError) as e:
        raise ResultError("%s: cannot open as HDF5: %s" % (path, e))


def open_run(path, case=None):
    """The run at the root of `path`, or the case group `case` of a sweep file."""
    f = open_file(path)
    if case:
        key = case.strip("/")
        if key not in f:
            cases = list_cases(f)
            raise ResultError("%s: no case %r; cases: %s" % (path, case, ", ".join(cases) or "none"))
        return Run(f, key, path=path)
    return Run(f, "", path=path)


def open_runs(paths, cases=None, family=None):
    """Runs from several files: each run file gives its root run, each sweep file its case
    groups (all, or those named in `cases`, or those whose name starts with `family`)."""
    runs = []
    for p in paths:
        f = open_file(p)
        names = list_cases(f)
        if not names:
            r = Run(f, "", path=p)
            if (not cases or r.name in cases) and (not family or r.name.startswith(family)):
                runs.append(r)
            continue
        for n in names:
            if cases and n not in cases:
                continue
            if family and not n.startswith(family):
                continue
            runs.append(Run(f, n, path=p))
    return runs


def read_summary(f):
    """The /summary table of a sweep file as a dict of columns (compound dataset or group
    of equal-length datasets), or None."""
    if "summary" not in f:
        return None
    s = f["summary"]
    if isinstance(s, h5py.Dataset) and s.dtype.names:
        data = s[...]
        return {n: np.array([x.decode() if isinstance(x, bytes) else x for x in data[n]])
                for n in s.dtype.names}
    if isinstance(s, h5py.Group):
        return {k: s[k].asstr()[...] if h5py.check_string_dtype(s[k].dtype) else s[k][...]
                for k in s.keys() if isinstance(s[k], h5py.Dataset)}
    return None


# -- geometry shared by the 3D renderers --------------------------------------------------
def canonical_frame(pos, xy):
    """Centre a shape (N x 3) and rotate it onto its principal axes: x = largest variance,
    z = smallest ("up").  Signs follow the flat sheet (x along the sheet's x, y along its
    y, z = x cross y) so the same sheet looks the same way up at every time; the frame is
    right-handed, so faces that are counter-clockwise in the plane keep +z normals when
    flat."""
    c = pos - pos.mean(axis=0)
    cov = c.T @ c / len(c)
    evals, evecs = np.linalg.eigh(cov)          # ascending
    e1, e2 = evecs[:, 2], evecs[:, 1]
    flat = xy - xy.mean(axis=0)
    if np.dot(c @ e1, flat[:, 0]) < 0:
        e1 = -e1
    if np.dot(c @ e2, flat[:, 1]) < 0:
        e2 = -e2
    e3 = np.cross(e1, e2)
    return c @ np.column_stack([e1, e2, e3])


def crossing_faces(pos, edges, faces, tol=1e-12):
    """Where a shape passes through itself: a boolean per face, True for every triangle
    crossed by an edge that shares no node with it and for the triangles holding such an
    edge, and the number of such (edge, triangle) crossings.  The same rules as the
    library's self-check (src/model/selfcheck.c): the end points strictly on opposite
    sides of the plane (beyond tol times the configuration's size), the line through the
    closed triangle.  Bounding boxes select the candidate pairs, so it stays quick."""
    pos = np.asarray(pos, float)
    P, Q = pos[edges[:, 0]], pos[edges[:, 1]]
    A, B, C = pos[faces[:, 0]], pos[faces[:, 1]], pos[faces[:, 2]]
    elo, ehi = np.minimum(P, Q), np.maximum(P, Q)
    flo, fhi = np.minimum(np.minimum(A, B), C), np.maximum(np.maximum(A, B), C)
    marked = np.zeros(len(faces), bool)
    count = 0
    for e0 in range(0, len(edges), 512):
        sl = slice(e0, e0 + 512)
        near = np.all((elo[sl, None, :] <= fhi[None, :, :]) & (flo[None, :, :] <= ehi[sl, None, :]),
                      axis=2)
        ei, fi = np.nonzero(near)
        ei = ei + e0
        share = np.zeros(len(ei), bool)
        for s in range(2):
            for c in range(3):
                share |= edges[ei, s] == faces[fi, c]
        ei, fi = ei[~share], fi[~share]
        if len(ei) == 0:
            continue
        p, q, a, b, c = P[ei], Q[ei], A[fi], B[fi], C[fi]
        n = np.cross(b - a, c - a)
        sp = np.einsum("ij,ij->i", n, p - a)
        sq = np.einsum("ij,ij->i", n, q - a)
        size = np.sqrt(np.max([np.sum(v * v, axis=1) for v in (b - a, c - a, c - b, p - a, q - a)],
                              axis=0))
        t = tol * size * np.linalg.norm(n, axis=1)
        opposite = ((sp > t) & (sq < -t)) | ((sp < -t) & (sq > t))

        def vol(u, v):
            return np.einsum("ij,ij->i", np.cross(u - p, v - p), q - p)
        w = np.array([vol(a, b), vol(b, c), vol(c, a)])
        inside = np.all(w >= 0, axis=0) | np.all(w <= 0, axis=0)
        hit = opposite & inside
        count += int(hit.sum())
        marked[fi[hit]] = True
        for e in np.unique(ei[hit]):
            # The triangles that hold edge e: both its end points are corners.
            holds = np.sum(np.isin(faces, edges[e]), axis=1) == 2
            marked[holds] = True
    return marked, count


def k_limit(run, idx, klim=None, percentile=99.0):
    """Colour limit of K (the range is -limit .. limit) and whether some values lie
    beyond it.  The default is a high percentile of |K| over interior nodes at outputs
    idx, not the maximum: angle deficits spike at a few nodes (vein junctions, creases)
    and would wash out the rest of the map."""
    absK = np.concatenate([np.abs(run.curvature(j)[run.interior]) for j in idx])
    m = klim if klim else float(np.percentile(absK, percentile)) if absK.size else 0.0
    if not m > 0:
        m = float(absK.max()) if absK.size and absK.max() > 0 else 1.0
    return m, bool(absK.size and absK.max() > m)


def fit_line(w, K):
    """Least-squares K = slope w + intercept and Pearson r (NaN when either is constant)."""
    w = np.asarray(w, float)
    K = np.asarray(K, float)
    wm, Km = w.mean(), K.mean()
    sww = np.sum((w - wm) ** 2)
    sKK = np.sum((K - Km) ** 2)
    swK = np.sum((w - wm) * (K - Km))
    slope = swK / sww if sww > 0 else np.nan
    intercept = Km - slope * wm if sww > 0 else np.nan
    r = swK / np.sqrt(sww * sKK) if sww > 0 and sKK > 0 else np.nan
    return slope, intercept, r


# -- script conventions -------------------------------------------------------------------
def use_agg():
    import matplotlib
    matplotlib.use("Agg")


def figure_parser(doc, case_help, prefix_help="output prefix: writes PREFIX.png and PREFIX.pdf",
                  times=False, dpi=120):
    """The command line every one-figure script shares: RESULT PREFIX [--case C] [--dpi D],
    and with times=True also --times T ...; the caller adds its own options."""
    import argparse
    ap = argparse.ArgumentParser(description=doc,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("result", help="result file (run or sweep)")
    ap.add_argument("prefix", help=prefix_help)
    ap.add_argument("--case", help=case_help)
    if times:
        ap.add_argument("--times", type=float, nargs="+",
                        help="output times to draw (default 5 10 25 50 when stored)")
    ap.add_argument("--dpi", type=float, default=dpi,
                    help="resolution in dots per inch (default %g)" % dpi)
    return ap


# Formats every figure is written in; plot_all's --png-only narrows it for quick looks.
FORMATS = ["png", "pdf"]


def save(fig, prefix, dpi=120, formats=None):
    """Writes prefix.png and prefix.pdf (creating the folder); returns the paths."""
    formats = formats or FORMATS
    d = os.path.dirname(prefix)
    if d:
        os.makedirs(d, exist_ok=True)
    out = []
    for ext in formats:
        p = "%s.%s" % (prefix, ext)
        fig.savefig(p, dpi=dpi)
        out.append(p)
    return out


def fail(msg, code=1):
    """One-line reason on stderr, then exit (scripts only)."""
    prog = os.path.basename(sys.argv[0])
    sys.stderr.write("%s: %s\n" % (prog, msg))
    sys.exit(code)


def w_extend(values, lo=0.0, hi=1.0):
    """Colour-bar 'extend' for w shown on [lo, hi]: arrows where the data leave the range
    (the source node under initial = zero_pressure holds w far below 0)."""
    below = any(float(np.min(v)) < lo - 1e-9 for v in values)
    above = any(float(np.max(v)) > hi + 1e-9 for v in values)
    return {(False, False): "neither", (True, False): "min", (False, True): "max",
            (True, True): "both"}[(below, above)]


def text_sizes(fig_width):
    """Font sizes in points for a figure fig_width inches wide, so that text stays
    readable when the saved figure is viewed whole (shrunk to a page or a screen): at
    least 1/80 of the figure's width for the smallest text (tick labels), never below 10
    pt.  Returns dict(tick, label, title)."""
    tick = max(10.0, fig_width * 72.0 / 80.0 * 1.05)
    return dict(tick=tick, label=tick * 1.1, title=tick * 1.25)


def style_colorbar(cb, sizes, label):
    """Colour bar label and tick labels at the figure's text sizes."""
    cb.set_label(label, fontsize=sizes["label"])
    cb.ax.tick_params(labelsize=sizes["tick"])
    cb.ax.yaxis.get_offset_text().set_fontsize(sizes["tick"])
    cb.ax.xaxis.get_offset_text().set_fontsize(sizes["tick"])


def tau_text(run):
    t = run.tau
    return (r"$\tau$ = %.3g" % t) if t is not None and np.isfinite(t) else r"$\tau$ n/a"
