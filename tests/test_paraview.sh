#!/usr/bin/env bash
# The XDMF index read by the reader a user really has: ParaView 5.11 (Debian's paraview and
# python3-paraview), headless through pvpython. For a shape run, a flow-only run and a
# sweep file (two cases), `veinmorph xdmf` writes the default (XDMF 3) index and the
# --form xdmf2 one; tests/paraview_check.py opens the first with what OpenDataFile picks
# and with both Xdmf3 readers, the second with the legacy XDMFReader, and compares time
# steps, points, triangles, array names and every value with the HDF5 file. It also checks
# that each form fails with the other reader (so the check itself can fail). Skips (exit
# 77) only when pvpython is missing; CI installs it (.ci/packages).
#   tests/test_paraview.sh VEINMORPH [SOURCE_DIR]
set -u
pvpython=$(command -v pvpython || true)
if [ -z "$pvpython" ]; then
    echo "skip: pvpython not found (apt-get install paraview python3-paraview)"
    exit 77
fi
veinmorph=$(realpath "$1")
src=${2:-$(cd "$(dirname "$0")/.." && pwd)}

work=$(mktemp -d /tmp/vm_test_paraview_XXXXXX)
trap 'rm -rf "$work"' EXIT
cd "$work" || exit 1
fail() { echo "FAIL: $*" >&2; exit 1; }

# Small scenes: a 7-node-midline mesh (37 nodes, 54 faces), four output times.
printf '[mesh]\nmidline = 7\nhalf_rows = 3\n[flow]\nt_end = 3\n' >shape.ini
printf '[mesh]\nmidline = 7\nhalf_rows = 3\n[flow]\nt_end = 4\n[mechanics]\nenabled = false\n' >flow.ini
printf '[sweep]\nbase = shape.ini\n[vary]\nflow.Rp = 0.001 0.1\n' >sweep.ini
"$veinmorph" run shape.ini -o shape.h5 --quiet || fail "run shape.ini"
"$veinmorph" run flow.ini -o flow.h5 --quiet || fail "run flow.ini"
"$veinmorph" sweep sweep.ini -o sweep.h5 --quiet -j 1 || fail "sweep sweep.ini"
cases=$(/usr/bin/python3 -c 'import h5py; print(" ".join(k for k in h5py.File("sweep.h5") if "mesh" in h5py.File("sweep.h5")[k]))')
[ "$(echo "$cases" | wc -w)" -eq 2 ] || fail "sweep.h5 holds cases '$cases', expected two"

specs=()
for run in shape flow; do
    "$veinmorph" xdmf $run.h5 -o $run.xmf >/dev/null || fail "xdmf $run.h5"
    "$veinmorph" xdmf $run.h5 --form xdmf2 -o ${run}_2.xmf >/dev/null || fail "xdmf2 $run.h5"
    specs+=("open,$run.xmf,$run.h5" "Xdmf3ReaderT,$run.xmf,$run.h5" "XDMFReader,${run}_2.xmf,$run.h5")
done
specs+=("!XDMFReader,shape.xmf,shape.h5" "!Xdmf3ReaderS,shape_2.xmf,shape.h5")
"$veinmorph" xdmf sweep.h5 >/dev/null || fail "xdmf sweep.h5"
for c in $cases; do
    "$veinmorph" xdmf sweep.h5 --case "$c" --form xdmf2 -o "sweep_${c}_2.xmf" >/dev/null ||
        fail "xdmf2 sweep.h5 --case $c"
    specs+=("open,sweep_$c.xmf,sweep.h5,$c" "XDMFReader,sweep_${c}_2.xmf,sweep.h5,$c")
done

# ParaView prints its readers' complaints on stderr; keep them for a failure's report.
if "$pvpython" --force-offscreen-rendering "$src/tests/paraview_check.py" "${specs[@]}" \
    >check.log 2>check.err; then
    cat check.log
    n=$(grep -c '^ok: ' check.log)
    echo "paraview: $n passed, 0 failed"
else
    cat check.log
    grep -v '^ *#\|^ *major\|^ *minor\|^ *[0-9]* *0x' check.err | head -40 >&2
    n=$(grep -c '^ok: ' check.log)
    echo "paraview: $n passed, $(grep -c '^FAIL' check.log) failed"
    exit 1
fi
