#!/usr/bin/env bash
# The whole test suite, as the README and CI run it: a warnings-as-errors build in
# build-test/ and every registered test. Run from the repository root.
set -euo pipefail
cd "$(dirname "$0")/.."
builddir=${VM_TEST_BUILDDIR:-build-test}
if [ -d "$builddir" ]; then
    meson setup --reconfigure "$builddir" --werror --buildtype=debugoptimized >/dev/null
else
    meson setup "$builddir" --werror --buildtype=debugoptimized >/dev/null
fi
ninja -C "$builddir"
meson test -C "$builddir" --print-errorlogs --num-processes 2
