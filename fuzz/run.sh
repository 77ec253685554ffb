#!/usr/bin/env bash
# A fuzzing session: builds the fuzz targets with clang's libFuzzer, ASan and UBSan in
# build-fuzz/, then fuzzes each target in turn, starting from its corpus in fuzz/corpus/.
#   fuzz/run.sh [SECONDS]   total time, shared by the targets (default 60)
# Environment: VM_FUZZ_TARGETS="scene sweep field inverse" (which ones), VM_FUZZ_KEEP=1 (merge the
# new inputs that add coverage into fuzz/corpus/, for a developer who wants to commit them).
# A crash stops the session with a non-zero exit; the input is copied into the corpus as
# crash-* (commit it: every input that ever crashed stays a regression test) and printed in
# base64 so a CI log alone is enough to reproduce it. Prints the executions and seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
total=${1:-60}
targets=(${VM_FUZZ_TARGETS:-scene sweep field inverse})
builddir=${VM_FUZZ_BUILDDIR:-build-fuzz}

cc=${VM_FUZZ_CC:-clang}
probe=$(mktemp -d)
# The targets' scratch folders go under one RAM-backed folder removed at the end (a target
# that aborts, or libFuzzer's exit at max_total_time, skips the targets' own cleanup).
scratch=$(mktemp -d -p /dev/shm 2>/dev/null || mktemp -d)
export TMPDIR=$scratch
trap 'rm -rf "$probe" "$scratch"' EXIT
printf 'int LLVMFuzzerTestOneInput(const char *d, unsigned long n) { return (int)(n && d[0]); }\n' \
    > "$probe/p.c"
if ! "$cc" -fsanitize=fuzzer,address,undefined "$probe/p.c" -o "$probe/p" 2>/dev/null; then
    echo "fuzz/run.sh: $cc cannot build libFuzzer targets (install clang and libclang-rt-14-dev); skipped"
    exit 0
fi

opts=(--buildtype=debugoptimized --werror -Dfuzz=true -Db_sanitize=address,undefined -Db_lundef=false)
if [ -d "$builddir" ]; then
    CC=$cc meson setup --reconfigure "$builddir" "${opts[@]}" >/dev/null
else
    CC=$cc meson setup "$builddir" "${opts[@]}" >/dev/null
fi
ninja -C "$builddir" fuzz/fuzz_scene fuzz/fuzz_sweep fuzz/fuzz_field fuzz/fuzz_inverse >/dev/null

per=$(( total / ${#targets[@]} ))
[ "$per" -ge 1 ] || per=1
runs_all=0
secs_all=0
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
export ASAN_OPTIONS=detect_leaks=1
export LSAN_OPTIONS=suppressions=$PWD/tests/lsan.supp:print_suppressions=0
for t in "${targets[@]}"; do
    work="$probe/$t"
    mkdir -p "$work/new" "$work/art"
    dict=()
    [ "$t" = field ] || dict=(-dict=fuzz/scene.dict)
    set +e
    "$builddir/fuzz/fuzz_$t" -max_total_time="$per" -max_len=4096 -timeout=10 -rss_limit_mb=4096 \
        -print_final_stats=1 -artifact_prefix="$work/art/" "${dict[@]}" \
        "$work/new" "fuzz/corpus/$t" >"$work/log" 2>&1
    rc=$?
    set -e
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$work/log" | tail -1)
    secs=$(sed -n 's/^Done [0-9]* runs in \([0-9]*\) second.*/\1/p' "$work/log" | tail -1)
    runs=${runs:-0}
    secs=${secs:-$per}
    runs_all=$((runs_all + runs))
    secs_all=$((secs_all + secs))
    echo "fuzz $t: $runs executions in $secs s, corpus $(ls "fuzz/corpus/$t" | wc -l) + $(ls "$work/new" | wc -l) new"
    if [ "$rc" -ne 0 ]; then
        tail -60 "$work/log"
        for a in "$work"/art/*; do
            [ -e "$a" ] || continue
            cp "$a" "fuzz/corpus/$t/crash-$(basename "$a" | sed 's/^[a-z]*-//')"
            echo "finding in $t: $(basename "$a"), saved as fuzz/corpus/$t/; base64:"
            base64 -w 0 "$a"
            echo
        done
        echo "fuzz: $runs_all executions in $secs_all s: FAILED ($t)"
        exit 1
    fi
    if [ "${VM_FUZZ_KEEP:-0}" = 1 ] && [ -n "$(ls "$work/new")" ]; then
        before=$(ls "fuzz/corpus/$t" | wc -l)
        "$builddir/fuzz/fuzz_$t" -merge=1 "fuzz/corpus/$t" "$work/new" >/dev/null 2>&1
        echo "fuzz $t: kept $(( $(ls "fuzz/corpus/$t" | wc -l) - before )) new inputs in fuzz/corpus/$t/"
    fi
done
echo "fuzz: $runs_all executions in $secs_all s, no findings"
