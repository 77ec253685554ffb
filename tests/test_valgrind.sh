#!/usr/bin/env bash
# valgrind memcheck of `veinmorph run` on a small scene with every stage (fork design, flow,
# shapes, curvature, regression, tau fit) and of one failing run: no memory errors and no
# leaks (definite, indirect or possible; libgomp's thread pool is suppressed, see
# valgrind.supp). Registered only in builds without sanitizers.
#   tests/test_valgrind.sh path/to/veinmorph path/to/valgrind.supp
set -u
vm=$(readlink -f "$1")
supp=$(readlink -f "$2")
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
printf '[mesh]\nmidline = 7\nhalf_rows = 3\n[flow]\nt_end = 4\n[design]\nfamily = fork\nrows = 0 2\n[analysis]\nregression_t_min = 0\n' >small.ini
vg=(valgrind --quiet --error-exitcode=99 --leak-check=full --show-leak-kinds=definite,indirect,possible
    --errors-for-leak-kinds=definite,indirect,possible --suppressions="$supp" --track-origins=yes)
passed=0
failed=0
"${vg[@]}" "$vm" run small.ini -o out.h5 --quiet 2>vg1.txt
rc=$?
if [ "$rc" -eq 0 ] && [ ! -s vg1.txt ]; then passed=$((passed + 1)); else
    failed=$((failed + 1)); echo "valgrind, good run: exit $rc"; cat vg1.txt; fi
# A run that fails after its file exists (the state overflows at t = 10) takes the cleanup paths.
printf '[mesh]\nmidline = 5\nhalf_rows = 2\n[flow]\nt_end = 300\noutput_every = 10\nPp = 1e307\nC = 20\n' >bad.ini
"${vg[@]}" "$vm" run bad.ini -o bad.h5 --quiet 2>vg2.txt
rc=$?
if [ "$rc" -eq 1 ] && [ "$(grep -vc '^veinmorph:' vg2.txt)" -eq 0 ]; then passed=$((passed + 1)); else
    failed=$((failed + 1)); echo "valgrind, failing run: exit $rc"; cat vg2.txt; fi
echo "test_valgrind: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
