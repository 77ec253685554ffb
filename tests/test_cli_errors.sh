#!/usr/bin/env bash
# Every error path of `veinmorph run`, end to end: each bad input must give a non-zero exit,
# exactly one line on stderr that names the file, line and key (or what else is wrong), and
# leave no output that looks complete (no file, or root attribute complete = 0). Then
# interruption: SIGINT/SIGTERM during a run keeps the finished output times in a valid file
# marked incomplete, and a second signal stops at once.
#   tests/test_cli_errors.sh path/to/veinmorph
# VM_SANITIZED=1 (set by tests/run.sh for the ASan build) skips the one case that needs a
# small address-space limit, which ASan's shadow memory cannot live with.
set -u
vm=$(readlink -f "$1")
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
passed=0
failed=0
ok() { passed=$((passed + 1)); }
bad() { failed=$((failed + 1)); echo "FAIL: $*" >&2; }

# complete attribute of a result file: 1, 0, "none" (no attribute) or "unreadable".
complete_of() {
    if ! h5dump -H "$1" >/dev/null 2>&1; then
        echo unreadable
        return
    fi
    local v
    v=$(h5dump -a /complete "$1" 2>/dev/null | sed -n 's/^ *(0): *//p')
    echo "${v:-none}"
}

# expect_fail NAME "NEEDLE1|NEEDLE2..." veinmorph-args...: non-zero exit, one stderr line
# holding every needle, and out.h5 absent or incomplete. With want_rc=N set (as in
# `want_rc=2 expect_fail ...`) the exit status must be N.
expect_fail() {
    local name=$1 needles=$2
    shift 2
    rm -f out.h5
    "$vm" "$@" >stdout.txt 2>stderr.txt
    local rc=$?
    local lines
    lines=$(wc -l <stderr.txt)
    if [ "$rc" -eq 0 ]; then
        bad "$name: exit 0"
        return
    fi
    if [ "$rc" -ge 128 ]; then
        bad "$name: killed by signal $((rc - 128)) (a crash, not an error exit)"
        return
    fi
    if [ -n "${want_rc:-}" ] && [ "$rc" -ne "$want_rc" ]; then
        bad "$name: exit $rc, want $want_rc: $(cat stderr.txt)"
        return
    fi
    if [ "$lines" -ne 1 ]; then
        bad "$name: $lines lines on stderr:"
        cat stderr.txt >&2
        return
    fi
    local IFS='|'
    for n in $needles; do
        if ! grep -qF -- "$n" stderr.txt; then
            bad "$name: message lacks '$n': $(cat stderr.txt)"
            return
        fi
    done
    if [ -e out.h5 ]; then
        local c
        c=$(complete_of out.h5)
        if [ "$c" = 1 ]; then
            bad "$name: out.h5 has complete = 1"
            return
        fi
    fi
    ok
}

small='[mesh]
midline = 5
half_rows = 2
[flow]
t_end = 2'
printf '%s\n' "$small" >small.ini

# A run that works, so the failures below are the inputs' fault.
if "$vm" run small.ini -o good.h5 --quiet 2>stderr.txt && [ "$(complete_of good.h5)" = 1 ] &&
    [ ! -s stderr.txt ]; then ok; else bad "small scene: did not run cleanly: $(cat stderr.txt)"; fi

# ---- files: a missing or unreadable input is bad input (exit 2); an output that cannot be
# written is a failed run (exit 1)
want_rc=2 expect_fail "missing scene" "missing.ini|cannot open|No such file" run missing.ini -o out.h5
mkdir folder.ini
want_rc=2 expect_fail "scene is a folder" "folder.ini|cannot read" run folder.ini -o out.h5
printf '[design]\nfile = nowhere.ini\n' >nodesign.ini
want_rc=2 expect_fail "missing design file" "nodesign.ini:2|[design] file|nowhere.ini" run nodesign.ini -o out.h5
printf '[mesh]\nmidline = 5\nhalf_rows = 2\n[design]\nfamily = explicit\nresistance_file = r.csv\n' >nores.ini
want_rc=2 expect_fail "missing resistance file" "nores.ini:6|resistance_file|r.csv" run nores.ini -o out.h5
printf '[mechanics]\nfluid_field = w.csv\n' >nofield.ini
want_rc=2 expect_fail "missing field file" "nofield.ini:2|fluid_field|w.csv" run nofield.ini -o out.h5
want_rc=2 expect_fail "no output file" "no output file" run small.ini
want_rc=1 expect_fail "output in a missing folder" "no/such/folder/out.h5|No such file" run small.ini -o no/such/folder/out.h5
if [ -e no ]; then bad "missing folder: something was created"; else ok; fi
expect_fail "output is a folder" "folder.ini" run small.ini -o folder.ini
expect_fail "output on a full disk" "/dev/full" run small.ini -o /dev/full --quiet
# A disk that fills up during the run: a 64 KiB file-size limit (SIGXFSZ ignored, so writes
# fail with EFBIG as on a full disk) on a run that writes more.
printf '[mesh]\nmidline = 13\nhalf_rows = 6\n[flow]\nt_end = 20\n' >big.ini
(
    trap '' XFSZ
    ulimit -f 64
    expect_fail "disk full mid-run" "out.h5" run big.ini -o out.h5 --quiet
    echo "$passed $failed" >counts.txt
)
read -r passed failed <counts.txt

# ---- INI syntax
printf '[mesh]\nmidline 5\n' >syntax.ini
expect_fail "malformed line" "syntax.ini:2|malformed line" run syntax.ini -o out.h5
printf '[meshes]\nmidline = 5\n' >section.ini
expect_fail "unknown section" "section.ini:2|unknown section [meshes]|allowed" run section.ini -o out.h5
printf '[mesh]\nmidlne = 5\n' >key.ini
expect_fail "unknown key" "key.ini:2|midlne|unknown key|allowed" run key.ini -o out.h5
printf '[mesh]\nMidline = 5\n' >case.ini
expect_fail "key in the wrong case" "case.ini:2|did you mean 'midline'" run case.ini -o out.h5
printf '[mesh]\nmidline = 5\nhalf_rows = 2\nmidline = 7\n' >dup.ini
expect_fail "duplicate key" "dup.ini:4|given twice|line 2" run dup.ini -o out.h5
printf 'midline = 5\n' >nosection.ini
expect_fail "key outside a section" "nosection.ini:1|outside any section" run nosection.ini -o out.h5
printf '[design]\nfile = d.ini\n' >withdesign.ini
printf '[design]\nfamily = fork\n[flow]\nC = 1\n' >d.ini
expect_fail "design file with another section" "d.ini:4|unknown section [flow]" run withdesign.ini -o out.h5
printf '[mesh]\nmidline = 5\x00\n' >nul.ini
expect_fail "NUL byte" "nul.ini:2|NUL" run nul.ini -o out.h5
long=$(printf 'x%.0s' $(seq 1 300))
printf '[output]\nfile = %s\n' "$long" >long.ini
expect_fail "over-long line" "long.ini:2|longer than" run long.ini -o out.h5

# ---- numbers
for v in nan inf -inf 1e400 abc 2x 0x10 ''; do
    printf '[flow]\nC = %s\n' "$v" >num.ini
    expect_fail "flow.C = '$v'" "num.ini:2|[flow] C|allowed" run num.ini -o out.h5
done
printf '[flow]\nC = -0\n' >zero.ini
expect_fail "flow.C = -0" "zero.ini:2|[flow] C|must be > 0" run zero.ini -o out.h5
printf '[mesh]\nmidline = 1\n' >m1.ini
expect_fail "midline = 1" "m1.ini:2|midline|>= 2" run m1.ini -o out.h5
printf '[mesh]\nmidline = 99999999999\n' >mbig.ini
expect_fail "midline beyond int" "mbig.ini:2|midline|range of int" run mbig.ini -o out.h5
printf '[mesh]\nmidline = 5\nhalf_rows = 5\n' >hr.ini
expect_fail "half_rows = midline" "hr.ini:3|half_rows = 5 must be < midline = 5" run hr.ini -o out.h5
printf '[flow]\nt_end = 10\noutput_every = 3\n' >div.ini
expect_fail "output_every does not divide t_end" "div.ini|t_end = 10|output_every = 3" run div.ini -o out.h5
expect_fail "--set not a number" "--set flow.dt=abc|not a number" run small.ini -o out.h5 --set flow.dt=abc
expect_fail "--set unknown key" "--set flow.dtt=1|unknown key" run small.ini -o out.h5 --set flow.dtt=1
expect_fail "--set malformed" "--set flowdt|SECTION.KEY=VALUE" run small.ini -o out.h5 --set flowdt
expect_fail "unknown option" "unknown option --frobnicate" run small.ini --frobnicate

# ---- command-line conventions (getopt_long in every command)
# The spellings of an option's value all work and mean the same; "--" ends the options.
rm -f o1.h5 o2.h5 o3.h5 -- -x.ini
"$vm" run -q -oo1.h5 small.ini 2>conv.err && "$vm" run --output=o2.h5 --set=flow.t_end=2 -q \
    small.ini 2>>conv.err && cp small.ini ./-x.ini && "$vm" run -q -o o3.h5 -- -x.ini 2>>conv.err
if [ "$(complete_of o1.h5)" = 1 ] && [ "$(complete_of o2.h5)" = 1 ] && [ "$(complete_of o3.h5)" = 1 ] &&
    [ ! -s conv.err ]; then ok; else bad "-oFILE / --output=FILE / --: $(cat conv.err)"; fi
want_rc=2 expect_fail "-o - refused" "-o -|standard output" run small.ini -o -
if [ -e ./- ]; then bad "-o -: a file named - was written"; else ok; fi
want_rc=2 expect_fail "--output=- refused" "standard output" run small.ini --output=-
want_rc=2 expect_fail "xdmf -o - refused" "standard output" xdmf good.h5 -o -
want_rc=2 expect_fail "export-spice -o - refused" "standard output" export-spice small.ini -o -
want_rc=2 expect_fail "option without its value" "-o needs a value" run small.ini -o
want_rc=2 expect_fail "flag given a value" "--quiet takes no value" run small.ini -o out.h5 --quiet=1
want_rc=2 expect_fail "two scenes" "one scene file at a time" run small.ini small.ini -o out.h5
want_rc=2 expect_fail "-j not a number" "-j abc|not an integer|1 .. 1024" sweep x.ini -j abc
want_rc=2 expect_fail "-j 0" "-j 0|out of range" sweep x.ini -j0
want_rc=2 expect_fail "bench --midline abc" "--midline abc|not an integer" bench shape --midline abc
want_rc=2 expect_fail "bench --midline 1" "--midline 1|out of range|2 .." bench shape --midline=1
want_rc=2 expect_fail "bench --half-rows not below --midline" "--half-rows 9|--midline 9" bench shape \
    --midline 9 --half-rows 9
want_rc=2 expect_fail "bench --repeats 2x" "--repeats 2x|not an integer" bench flow --repeats 2x
want_rc=2 expect_fail "bench --factor unknown" "--factor lu|allowed" bench shape --factor lu
# Missing input files of the other commands: exit 2 as well.
want_rc=2 expect_fail "sweep: missing sweep file" "nothere.ini" sweep nothere.ini -o out.h5
want_rc=2 expect_fail "design: missing inverse file" "nothere.ini" design nothere.ini -o out.h5
want_rc=2 expect_fail "info: missing result file" "nothere.h5" info nothere.h5
want_rc=2 expect_fail "xdmf: missing result file" "nothere.h5" xdmf nothere.h5
want_rc=2 expect_fail "export-spice: missing scene" "nothere.ini" export-spice nothere.ini -o n.cir
# -V and --version, alone and after every command: the same lines, the version first
# (then the BLAS linked and loaded).
want=$("$vm" --version)
for cmd in "" run sweep design info xdmf export-spice bench "bench flow" "bench shape"; do
    for flag in -V --version; do
        # shellcheck disable=SC2086
        got=$("$vm" $cmd $flag 2>&1)
        if [ "$?" -eq 0 ] && [ "$got" = "$want" ] && echo "$got" | grep -qE '^veinmorph [0-9]+\.[0-9]+\.[0-9]+'; then
            ok
        else
            bad "veinmorph $cmd $flag: '$got' (want '$want')"
        fi
    done
done
# info --json: valid JSON that says what the text says.
if "$vm" info --json good.h5 >info.json 2>info.err &&
    /usr/bin/python3 -c '
import json, sys
d = json.load(open("info.json"))
assert d["file"] == "good.h5" and d["complete"] is True, d["complete"]
assert d["attributes"]["mesh.midline"] == 5 and d["attributes"]["flow.t_end"] == 2
paths = {o["path"]: o for o in d["objects"]}
assert paths["/flow/relative_fluid"]["type"] == "dataset"
assert paths["/flow/relative_fluid"]["shape"] == [3, 19], paths["/flow/relative_fluid"]
assert paths["/mesh"]["type"] == "group" and paths["/mesh"]["attributes"]["source"] >= 0
' 2>json.err; then ok; else bad "info --json: $(cat info.err json.err)"; fi

# ---- designs
printf '%s\n[design]\nfamily = explicit\nmajor = 0,0-0,1 2,0-2,1 9,9-9,10\n' "$small" >offmesh.ini
expect_fail "edge not on the mesh" "offmesh.ini:8|major|edge 3 '9,9-9,10'|not on the mesh" run offmesh.ini -o out.h5
printf '%s\n[design]\nfamily = explicit\nmajor = 0,0-0,2\n' "$small" >notnb.ini
expect_fail "edge ends not neighbours" "notnb.ini:8|not neighbours" run notnb.ini -o out.h5
printf '%s\n[design]\nfamily = explicit\nmajor = 1,2-1,3\n' "$small" >nopath.ini
expect_fail "design with no path from the source" "no path of major veins from the source" run nopath.ini -o out.h5
printf '%s\n[design]\nfamily = fork\nrows = 0 7\n' "$small" >rows.ini
expect_fail "design row off the mesh" "rows.ini:8|row 7 is not on the mesh" run rows.ini -o out.h5
printf '%s\n[design]\nfamily = loop\n' "$small" >loop.ini
expect_fail "loop without spacing" "loop.ini|family loop needs spacing" run loop.ini -o out.h5
printf '%s\n[design]\nfamily = explicit\nresistance_file = r.csv\n' "$small" >res.ini
printf '1 2 3\n' >r.csv
expect_fail "resistance count" "r.csv holds 3 resistances|edges" run res.ini -o out.h5
printf '1 -2 3\n' >r.csv
expect_fail "negative resistance" "r.csv:1|resistance 2|> 0" run res.ini -o out.h5

# ---- prescribed fields and corrupt HDF5
printf '%s\n[mechanics]\nfluid_field = f.h5:/flow/relative_fluid\n' "$small" >field.ini
printf 'not hdf5\n' >f.h5
expect_fail "field file not HDF5" "f.h5|not an HDF5 file" run field.ini -o out.h5
size=$(stat -c %s good.h5)
for cut in 0 100 1000 $((size / 2)) $((size - 100)); do
    head -c "$cut" good.h5 >f.h5
    expect_fail "field file truncated at $cut of $size bytes" "f.h5" run field.ini -o out.h5
done
cp good.h5 f.h5
expect_fail "field dataset missing" "f.h5|no dataset /nothing" run field.ini -o out.h5 \
    --set mechanics.fluid_field=f.h5:/nothing
expect_fail "field of the wrong mesh" "f.h5|3 x 19 values|29 nodes" run field.ini -o out.h5 --set mesh.midline=7 \
    --set mesh.half_rows=2
printf '0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n0 0 0 nan 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n' >w.csv
expect_fail "field holding nan" "w.csv: row 2, node 3|not finite" run field.ini -o out.h5 \
    --set mechanics.fluid_field=w.csv
expect_fail "field without mechanics" "fluid_field|mechanics.enabled = false" run field.ini -o out.h5 \
    --set mechanics.enabled=false

# ---- numbers that go bad during the run: stopped with the time and stage, never written
printf '[mesh]\nmidline = 5\nhalf_rows = 2\n[flow]\nt_end = 300\noutput_every = 10\nPp = 1e307\nC = 20\n[mechanics]\nenabled = false\n' >overflow.ini
expect_fail "state overflows mid-run (Pp = 1e307)" "t = 10|flow|non-finite" run overflow.ini -o out.h5 --quiet
n=$(h5dump -H -d /flow/time out.h5 2>/dev/null | sed -n 's/.*DATASPACE *SIMPLE { ( \([0-9]*\) ).*/\1/p')
if [ "$(complete_of out.h5)" = 0 ] && [ "${n:-x}" = 1 ]; then ok; else bad "overflow: complete $(complete_of out.h5), $n times"; fi
expect_fail "pressure overflows at t = 0 (Pp = 1e308)" "non-finite pressure|t = 0" run small.ini -o out.h5 \
    --quiet --set flow.Pp=1e308

# ---- memory: an absurd mesh is refused; a big one under a small address space fails cleanly
expect_fail "absurd mesh" "nodes|too large" run small.ini -o out.h5 --set mesh.midline=100000 \
    --set mesh.half_rows=99999
if [ "${VM_SANITIZED:-0}" != 1 ]; then
    (
        ulimit -v 1500000
        expect_fail "out of memory" "out of memory" run small.ini -o out.h5 --set mesh.midline=6000 \
            --set mesh.half_rows=5999
        echo "$passed $failed" >counts.txt
    )
    read -r passed failed <counts.txt
fi

# ---- interruption
printf '[flow]\nt_end = 400\n' >slow.ini
# wait_for_progress PID: until the run has written its first output time (or 60 s).
wait_for_progress() {
    for _ in $(seq 1 600); do
        grep -q '\[' run.err 2>/dev/null && return 0
        kill -0 "$1" 2>/dev/null || return 1
        sleep 0.1
    done
    return 1
}
for sig in INT TERM; do
    rm -f out.h5 run.err
    "$vm" run slow.ini -o out.h5 2>run.err &
    pid=$!
    wait_for_progress $pid
    kill -s $sig $pid
    wait $pid
    rc=$?
    last=$(tail -n 1 run.err)
    c=$(complete_of out.h5)
    n=$(h5dump -H -d /flow/time out.h5 2>/dev/null | sed -n 's/.*DATASPACE *SIMPLE { ( \([0-9]*\) ).*/\1/p')
    # A clean stop on request exits 128 + the signal (130 SIGINT, 143 SIGTERM), as a shell
    # reports a process the signal ended; the file is valid and marked incomplete.
    want=$((128 + $(kill -l $sig)))
    # The progress lines before it give the elapsed time and an estimate of the time left.
    first=$(grep -m 1 '^t = ' run.err)
    if [ "$rc" -eq "$want" ] && [ "$c" = 0 ] && [ "${n:-0}" -ge 1 ] &&
        echo "$first" | grep -qE '\[1/401\] .* [0-9.]+ s, ~[0-9.]+ (s|min [0-9]+ s|h [0-9]+ min) left$' &&
        echo "$last" | grep -q "interrupted after t = .* output times kept"; then
        ok
    else
        bad "SIG$sig: exit $rc (want $want), complete '$c', $n times, first line '$first', last line '$last'"
    fi
done
# info --json of the stopped run: valid JSON saying it is incomplete.
if "$vm" info --json out.h5 | /usr/bin/python3 -c '
import json, sys
d = json.load(sys.stdin)
assert d["complete"] is False and d["attributes"]["complete"] == 0
'; then ok; else bad "info --json of an interrupted run"; fi
# A second signal ends the process at once (killed by the signal, not a clean exit).
# An output time that takes seconds (a 6895-node sheet: 2791 nodes became too fast with
# OpenBLAS), so the second signal comes while the run is still finishing the time it was in.
rm -f out.h5 run.err
"$vm" run slow.ini -o out.h5 --set mesh.midline=101 --set mesh.half_rows=43 2>run.err &
pid=$!
wait_for_progress $pid
kill -s INT $pid
sleep 0.3 # two signals pending at once would merge into one
kill -s INT $pid
wait $pid
rc=$?
# Exit 130 either way; what tells the two apart is the clean stop's last line, which a
# process ended by the second signal never prints.
if [ "$rc" -eq 130 ] && [ "$(complete_of out.h5)" != 1 ] && ! grep -q "interrupted after" run.err; then
    ok
else
    bad "second SIGINT: exit $rc, last line '$(tail -n 1 run.err)'"
fi

# A sweep stopped by SIGINT: the file stays valid, the root and the stopped case are marked
# incomplete, and the case keeps the output times it finished.
printf '[sweep]\nbase = slow.ini\n[vary]\nflow.Rp = 0.001 0.01\n' >sweep.ini
rm -f sweep.h5 run.err
"$vm" sweep sweep.ini -o sweep.h5 -j 1 2>run.err &
pid=$!
# Wait for the first case's progress line: the second case is then running. (Polling the
# file with h5dump does not work: HDF5 locks a file open for writing, so h5dump only
# succeeded once the sweep had finished, and the signal came too late.)
for _ in $(seq 1 1200); do
    grep -q '^\[1/2\]' run.err 2>/dev/null && break
    kill -0 $pid 2>/dev/null || break
    sleep 0.05
done
sleep 0.5
kill -s INT $pid
wait $pid
rc=$?
# The case running at the signal is incomplete and keeps its finished times; a case that
# had finished stays complete with all 401 times.
cases_ok=1
stopped_seen=0
for g in slow_Rp=0.001 slow_Rp=0.01; do
    n=$(h5dump -H -d "/$g/flow/time" sweep.h5 2>/dev/null | sed -n 's/.*DATASPACE *SIMPLE { ( \([0-9]*\) ).*/\1/p')
    c=$(h5dump -a "/$g/complete" sweep.h5 2>/dev/null | sed -n 's/^ *(0): *//p')
    if [ "$c" = 0 ] && [ "${n:-0}" -ge 1 ]; then stopped_seen=1; fi
    if [ "$c" = 1 ] && [ "${n:-0}" != 401 ]; then cases_ok=0; fi
done
if [ "$rc" -eq 130 ] && [ "$(complete_of sweep.h5)" = 0 ] && [ "$cases_ok" = 1 ] &&
    [ "$stopped_seen" = 1 ] && ! grep -q warning run.err; then ok; else bad "sweep SIGINT: exit $rc, root $(complete_of sweep.h5), cases ok $cases_ok, stopped case seen $stopped_seen"; fi

# Provenance: the command line stored in the file is the one given, quoted so it can be
# pasted back into a shell (an argument with a space and one with a quote).
printf '[mesh]\nmidline = 5\nhalf_rows = 2\n[flow]\nt_end = 1\n' >prov.ini
"$vm" run prov.ini -o "my run.h5" --quiet --set "output.file=it's.h5" >/dev/null 2>&1
stored=$(h5dump -a /command_line "my run.h5" 2>/dev/null | sed -n 's/^ *(0): "\(.*\)"$/\1/p')
want="veinmorph run prov.ini -o 'my run.h5' --quiet --set 'output.file=it'\\''s.h5'"
[ "$stored" = "$want" ] && ok || bad "command_line '$stored', expected '$want'"
# Pasted back, it names the same arguments.
eval "set -- ${stored#veinmorph }"
[ "$#" = 7 ] && [ "$4" = "my run.h5" ] && [ "$7" = "output.file=it's.h5" ] && ok ||
    bad "command_line does not split back into the arguments: $*"

echo "test_cli_errors: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
