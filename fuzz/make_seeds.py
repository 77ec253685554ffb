#!/usr/bin/python3
"""Writes the seed inputs of fuzz/corpus/ from the repository's own scenes, designs and sweeps,
plus a few hand-made cases for the paths those files do not reach (explicit designs,
resistance and field files, --set, HDF5 fields). Run from anywhere; it overwrites only
files named seed-*. Inputs that the fuzzer found (crash-*, new-*) are kept beside them.
The layout of an input is described in fuzz/fuzz_common.h and in each target."""
import os
import re
import struct
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SEP = b"\n--8<--\n"


def put(target, name, data):
    d = os.path.join(HERE, "corpus", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, "seed-" + name), "wb") as f:
        f.write(data)


def read(*p):
    with open(os.path.join(ROOT, *p), "rb") as f:
        return f.read()


def scenes():
    for name in sorted(os.listdir(os.path.join(ROOT, "experiments"))):
        if not name.endswith(".ini"):
            continue
        text = read("experiments", name)
        if b"[sweep]" in text:
            continue
        m = re.search(rb"file\s*=\s*\.\./designs/(\S+)", text)
        if m:
            design = read("designs", m.group(1).decode())
            text = text.replace(m.group(0), b"file = design.ini")
            put("scene", name, text + SEP + design)
            # The same design on a small mesh (the target builds meshes of <= 400 nodes).
            if b"[mesh]" in text:
                small = re.sub(rb"half_rows\s*=\s*\d+", b"half_rows = 8",
                               re.sub(rb"midline\s*=\s*\d+", b"midline = 17", text))
            else:
                small = b"[mesh]\nmidline = 17\nhalf_rows = 8\n" + text
            put("scene", "small_" + name, small + SEP + design)
        else:
            put("scene", name, text)
    # Explicit designs: major edges, a resistance file (3 x 1 mesh: 7 nodes, 12 edges).
    put("scene", "explicit_major.ini",
        b"[mesh]\nmidline = 4\nhalf_rows = 1\n[design]\nfamily = explicit\n"
        b"major = 0,0-0,1 0,1-0,2\n  0,2-1,1\nratio = 10\n")
    put("scene", "explicit_res.ini",
        b"[mesh]\nmidline = 3\nhalf_rows = 1\n[design]\nfamily = explicit\nresistance_file = res.csv\n"
        + SEP + SEP + b"# one per edge\n" + b",".join([b"0.5"] * 6) + b"\n" + b" ".join([b"2"] * 6) + b"\n")
    put("scene", "field_csv.ini",
        b"[mesh]\nmidline = 3\nhalf_rows = 1\n[mechanics]\nfluid_field = field.csv\n"
        + SEP + SEP + SEP + b"0 0 0 0 0 0 0\n0.1,0.2,0.3,0.4,0.5,0.6,0.7\n")
    put("scene", "overrides.ini",
        b"[flow]\nt_end = 10\n" + SEP + b"[design]\nfamily = leaf\nspacing = 3\n" + SEP + SEP + SEP
        + b"design.file=design.ini\nflow.dt=0.005\nmesh.midline=9\nmesh.half_rows=4\n"
          b"output.store=pressure fluid\n")
    put("scene", "numbers.ini",
        b"[flow]\nC = -0\nRc = 1e400\nRp = nan\nPp = inf\ndt =\n")
    put("scene", "crlf_bom.ini", b"\xef\xbb\xbf[mesh]\r\nmidline = 5\r\nhalf_rows = 2\r\n")


def sweeps():
    scene_a = b"[flow]\nt_end = 10\n"
    scene_b = b"[mesh]\nmidline = 5\nhalf_rows = 2\n"
    put("sweep", "scenes.ini", b"[sweep]\nscenes = a.ini\n  b.ini\n" + SEP + scene_a + SEP + scene_b)
    put("sweep", "vary.ini",
        b"[sweep]\nbase = a.ini\n[vary]\nflow.Rp = 0.001 0.2\ndesign.ratio = 100 1000\n"
        b"mechanics.minimizer = newton lbfgs\n" + SEP + scene_a + SEP + scene_b)
    put("sweep", "paper.ini", read("experiments", "paper.ini") + SEP + scene_a + SEP + scene_b)


def fields():
    put("field", "csv_one_row", b"\x00\x02" + b"0.5 0.25 0.125\n")
    put("field", "csv_rows", b"\x00\x03" + b"# w per node\n0,0,0,0\n0.1,0.2,0.3,0.4\n\n1 1 1 1\n")
    put("field", "csv_bad", b"\x00\x01" + b"nan inf\n1e400 -0\n")
    try:
        import h5py
        import numpy as np
    except ImportError:
        return
    with tempfile.TemporaryDirectory() as tmp:
        def h5(name, mode, n_nodes, fill):
            p = os.path.join(tmp, name + ".h5")
            with h5py.File(p, "w") as f:
                fill(f)
            with open(p, "rb") as f:
                put("field", name, bytes([mode, n_nodes - 1]) + f.read())
        h5("h5_rows", 0, 4, lambda f: f.create_dataset("flow/relative_fluid",
                                                       data=np.linspace(0, 1, 12).reshape(3, 4)))
        h5("h5_one", 2, 3, lambda f: f.create_dataset("w", data=[0.1, 0.2, 0.3]))
        h5("h5_int", 2, 2, lambda f: f.create_dataset("w", data=np.array([[1, 2]], dtype="i4")))
        h5("h5_nan", 2, 2, lambda f: f.create_dataset("w", data=[np.nan, 1.0]))
        h5("h5_rank3", 2, 2, lambda f: f.create_dataset("w", data=np.zeros((1, 1, 2))))
        h5("h5_string", 2, 1, lambda f: f.create_dataset("w", data=np.array([b"abc"])))
        h5("h5_group", 2, 1, lambda f: f.create_group("w"))
        h5("h5_chunked", 0, 5, lambda f: f.create_dataset(
            "flow/relative_fluid", data=np.ones((4, 5)), chunks=(1, 5), compression="gzip"))


def inverse():
    small = b"[mesh]\nmidline = 5\nhalf_rows = 2\n"
    put("inverse", "design_bowl.ini", read("experiments", "inverse", "design_bowl.ini") + SEP + small)
    put("inverse", "csv.ini",
        b"[scene]\nfile = scene.ini\n[target]\nsource = csv\nfile = target.csv\ntimes = 5 10\n"
        b"weights = 1 2\n[search]\nspace = segments\nsegments = 3\n[bounds]\nratio = 10 1000\n"
        + SEP + small + SEP + b"0 0.1 0.2 0.1 0 0 0.1 0.2 0.1 0 0 0.1 0.2 0.1 0 0 0.1 0.2 0.1\n")
    put("inverse", "h5.ini",
        b"[scene]\nfile = scene.ini\n[target]\nsource = file\nfile = target.h5\n"
        b"dataset = /shape/gaussian_curvature\ntimes = 1\n" + SEP + small + SEP + SEP
        + b"not an HDF5 file\n")
    put("inverse", "saddle.ini",
        b"[target]\nsource = preset\npreset = alternating\namplitude = -0.02\nperiods = 2.5\n"
        b"times = 0 1e400 nan\n[output]\nforward = maybe\n")


scenes()
sweeps()
fields()
inverse()
