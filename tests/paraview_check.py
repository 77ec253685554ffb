"""Opens .xmf files written by `veinmorph xdmf` with ParaView's own readers (run by pvpython)
and checks what a user would see against the HDF5 result: the time steps, the number of
points and triangles, the point arrays, and the values at every time step.

  pvpython paraview_check.py SPEC [SPEC ...]
  SPEC = READER,VIEW.xmf,RESULT.h5[,CASE]   READER: open (what OpenDataFile picks),
                                            Xdmf3ReaderS, Xdmf3ReaderT or XDMFReader
  SPEC = !READER,...                        the reader must NOT read that file (a check
                                            that the test can fail)

Prints one line per SPEC; exit 0 when every SPEC holds, 1 otherwise.
"""
import os
import sys

import h5py
import numpy as np
from paraview import servermanager
import paraview.simple as pv
from vtkmodules.numpy_interface import dataset_adapter as dsa


class Mismatch(Exception):
    pass


def expect(cond, what):
    if not cond:
        raise Mismatch(what)


def open_with(reader, xmf):
    if reader == "open":
        return pv.OpenDataFile(xmf)
    if reader == "XDMFReader":
        return pv.XDMFReader(FileNames=[xmf])
    return getattr(pv, reader)(FileName=[xmf])


def check(reader, xmf, h5, case):
    """Raises Mismatch at the first difference; returns a summary line."""
    # ParaView's Xdmf3 readers resolve the .h5 wrongly from a bare file name ('r.xmf'
    # joined with 'r.h5' gives 'r.xmfr.h5'): give them the absolute path, as the GUI does.
    xmf = os.path.abspath(xmf)
    f = h5py.File(h5, "r")
    g = f[case] if case else f
    times = g["flow/time"][...]
    faces = g["mesh/faces"][...]
    shape = "shape" in g and "positions" in g["shape"]
    T = len(times)
    if shape:
        T = min(T, g["shape/positions"].shape[0])
    src = open_with(reader, xmf)
    expect(src is not None, "no reader opened %s" % xmf)
    name = src.GetXMLName()
    if reader == "open":
        expect(name.startswith("Xdmf3Reader"),
               "OpenDataFile picked %s, not an Xdmf3 reader" % name)
    src.UpdatePipelineInformation()
    steps = list(src.TimestepValues)
    expect(len(steps) == T, "%d time steps, the file holds %d" % (len(steps), T))
    expect(np.array_equal(np.array(steps), times[:T]),
           "time steps %s, /flow/time %s" % (steps, times[:T]))
    want_arrays = {"relative_fluid"} | ({"gaussian_curvature"} if shape else set())
    N, F = g["mesh/xy"].shape[0], faces.shape[0]
    for j, t in enumerate(steps):
        src.UpdatePipeline(t)
        out = servermanager.Fetch(src)
        if out.IsA("vtkMultiBlockDataSet"):
            expect(out.GetNumberOfBlocks() == 1, "%d blocks" % out.GetNumberOfBlocks())
            out = out.GetBlock(0)
        d = dsa.WrapDataObject(out)
        expect(out.GetNumberOfPoints() == N,
               "t=%g: %d points, the mesh has %d" % (t, out.GetNumberOfPoints(), N))
        expect(out.GetNumberOfCells() == F,
               "t=%g: %d cells, the mesh has %d faces" % (t, out.GetNumberOfCells(), F))
        cells = np.array([[out.GetCell(c).GetPointId(k) for k in range(3)]
                          for c in range(F) if out.GetCellType(c) == 5])
        expect(cells.shape == faces.shape and np.array_equal(cells, faces),
               "t=%g: the triangles are not /mesh/faces" % t)
        names = set(d.PointData.keys())
        expect(names == want_arrays, "t=%g: point arrays %s, expected %s"
               % (t, sorted(names), sorted(want_arrays)))
        pts = np.asarray(d.Points)
        if shape:
            ref = g["shape/positions"][j]
        else:
            ref = np.column_stack([g["mesh/xy"][...], np.zeros(N)])
        expect(np.array_equal(pts, ref), "t=%g: points differ from the result by %g"
               % (t, np.abs(pts - ref).max()))
        w = np.asarray(d.PointData["relative_fluid"])
        expect(np.array_equal(w, g["flow/relative_fluid"][j]),
               "t=%g: relative_fluid differs from /flow/relative_fluid[%d]" % (t, j))
        if shape:
            K = np.asarray(d.PointData["gaussian_curvature"])
            expect(np.array_equal(K, g["shape/gaussian_curvature"][j]),
                   "t=%g: gaussian_curvature differs from /shape/gaussian_curvature[%d]"
                   % (t, j))
    pv.Delete(src)
    last = g["flow/relative_fluid"][T - 1]
    return ("%s (%s) read %s%s: %d time steps, %d points, %d triangles, arrays %s; "
            "w[node %d] at t=%g is %.17g as in the HDF5"
            % (reader, name, os.path.basename(xmf), " case " + case if case else "", T, N, F,
               ",".join(sorted(want_arrays)), N // 2, times[T - 1], last[N // 2]))


def main(argv):
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    failed = 0
    for spec in argv:
        negate = spec.startswith("!")
        parts = spec.lstrip("!").split(",")
        reader, xmf, h5 = parts[:3]
        case = parts[3] if len(parts) > 3 else ""
        try:
            line = check(reader, xmf, h5, case)
            if negate:
                failed += 1
                print("FAIL: %s read %s, which it is expected not to read" % (reader, xmf))
            else:
                print("ok: " + line)
        except Mismatch as e:
            if negate:
                print("ok: %s does not read %s (%s), as expected" % (reader,
                                                                      os.path.basename(xmf), e))
            else:
                failed += 1
                print("FAIL: %s on %s: %s" % (reader, xmf, e))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
