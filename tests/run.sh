#!/usr/bin/env bash
# The whole test suite, as the README and CI run it, in two builds:
#   build-test/  warnings as errors, debugoptimized: every registered test;
#   build-asan/  the same with AddressSanitizer (leaks included) and UndefinedBehaviorSanitizer,
#                halting on the first report: every registered test again.
# Set VM_TEST_SANITIZE=0 to skip the second build (a quick local run). Run from anywhere.
set -euo pipefail
cd "$(dirname "$0")/.."

setup() { # builddir, extra meson options...
    local dir=$1
    shift
    if [ -d "$dir" ]; then
        meson setup --reconfigure "$dir" --werror --buildtype=debugoptimized "$@" >/dev/null
    else
        meson setup "$dir" --werror --buildtype=debugoptimized "$@" >/dev/null
    fi
}

builddir=${VM_TEST_BUILDDIR:-build-test}
setup "$builddir"
ninja -C "$builddir"
meson test -C "$builddir" --print-errorlogs --num-processes 2

if [ "${VM_TEST_SANITIZE:-1}" != 0 ]; then
    asandir=${VM_TEST_ASAN_BUILDDIR:-build-asan}
    setup "$asandir" -Db_sanitize=address,undefined -Db_lundef=false
    ninja -C "$asandir"
    # halt_on_error turns UBSan's reports (which gcc makes recoverable) into failures;
    # VM_TEST_LIGHT lets benchmark-like tests take a smaller case under the sanitizers.
    UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
        ASAN_OPTIONS=detect_leaks=1:abort_on_error=0:strict_string_checks=1:detect_stack_use_after_return=1 \
        LSAN_OPTIONS=suppressions=$PWD/tests/lsan.supp:print_suppressions=0 \
        VM_TEST_LIGHT=1 VM_SANITIZED=1 \
        meson test -C "$asandir" --print-errorlogs --num-processes 2
fi
