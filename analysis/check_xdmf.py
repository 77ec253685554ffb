#!/usr/bin/python3
"""Reads an .xmf written by `veinmorph xdmf` the way an XDMF reader would (each HDF
reference resolved from the .xmf's folder, each row selection applied: the XDMF 3 form
"file:path|start:stride:count:dims" and the XDMF 2 HyperSlab item) and checks every grid against the result file: Time equals /flow/time[j], the
geometry equals /shape/positions[j] (or /mesh/xy), the attributes equal row j of their
datasets, the topology equals /mesh/faces.  An independent reading of the format, to
catch a writer and a test that agree with each other but not with XDMF.

  check_xdmf.py VIEW.xmf RESULT.h5 [--case NAME]      exit 0 when every grid matches
"""
import argparse
import os
import sys

import numpy as np
import h5py
import xml.etree.ElementTree as ET


def read_item(item, base, cache):
    """The array a DataItem stands for (HDF with or without a selection, XML or HyperSlab)."""
    dims = [int(x) for x in item.get("Dimensions").split()]
    if item.get("ItemType") == "HyperSlab":
        block, source = list(item)
        b = np.array(block.text.split(), int).reshape(3, -1)
        data = read_item(source, base, cache)
        sl = tuple(slice(s, s + st * (c - 1) + 1, st) for s, st, c in b.T)
        out = data[sl]
        assert list(out.shape) == dims, "hyperslab gives %s, declared %s" % (out.shape, dims)
        return out
    if item.get("Format") == "XML":
        return np.array(item.text.split(), float).reshape(dims)
    ref = item.text.strip()
    ref, _, selection = ref.partition("|")
    fname, path = ref.split(":", 1)
    full = os.path.join(base, fname)
    if full not in cache:
        cache[full] = h5py.File(full, "r")
    d = cache[full][path]
    if not selection:
        assert list(d.shape) == dims, "%s is %s, declared %s" % (ref, d.shape, dims)
        return d[...]
    start, stride, count, whole = [[int(x) for x in f.split()] for f in selection.split(":")]
    assert list(d.shape) == whole, "%s is %s, the selection says %s" % (ref, d.shape, whole)
    assert count == dims, "%s: selection counts %s, declared %s" % (ref, count, dims)
    sl = tuple(slice(s, s + st * (c - 1) + 1, st) for s, st, c in zip(start, stride, count))
    out = d[sl]
    assert list(out.shape) == dims, "selection gives %s, declared %s" % (out.shape, dims)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("xmf")
    ap.add_argument("result")
    ap.add_argument("--case", default="")
    a = ap.parse_args(argv)
    base = os.path.dirname(os.path.abspath(a.xmf))
    cache = {}
    g = h5py.File(a.result, "r")
    if a.case:
        g = g[a.case]
    coll = ET.parse(a.xmf).getroot().find("Domain/Grid")
    assert coll.get("CollectionType") == "Temporal"
    grids = coll.findall("Grid")
    times = g["flow/time"][...]
    for j, grid in enumerate(grids):
        assert float(grid.find("Time").get("Value")) == times[j], "time %d" % j
        topo = grid.find("Topology")
        assert topo.get("TopologyType") == "Triangle"
        assert np.array_equal(read_item(topo.find("DataItem"), base, cache), g["mesh/faces"][...])
        geo = grid.find("Geometry")
        xyz = read_item(geo.find("DataItem"), base, cache)
        if geo.get("GeometryType") == "XYZ":
            assert np.array_equal(xyz.reshape(-1, 3), g["shape/positions"][j]), "geometry %d" % j
        else:
            assert np.array_equal(xyz.reshape(-1, 2), g["mesh/xy"][...])
        names = {"relative_fluid": "flow/relative_fluid",
                 "gaussian_curvature": "shape/gaussian_curvature"}
        for at in grid.findall("Attribute"):
            v = read_item(at.find("DataItem"), base, cache).reshape(-1)
            assert np.array_equal(v, g[names[at.get("Name")]][j]), "%s %d" % (at.get("Name"), j)
    print("%s: %d grids match %s%s" % (a.xmf, len(grids), a.result, ":/" + a.case if a.case else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
