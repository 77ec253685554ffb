#!/usr/bin/env bash
# The installed library, as another program sees it. Installs the build into a temporary
# DESTDIR (meson install --destdir), then:
#   (a) every installed public header compiles on its own (cc -fsyntax-only);
#   (b) libveinmorph.so exports exactly the public API: every defined dynamic symbol
#       (nm -D --defined-only) starts with vm_ and is declared VM_API in an installed
#       header, and every VM_API function of those headers is exported;
#   (c) tests/consumer/consumer.c builds with `cc consumer.c $(pkg-config --cflags --libs
#       veinmorph)` and nothing else (PKG_CONFIG_PATH at the temporary install), runs with
#       LD_LIBRARY_PATH there, and prints the same w at the source at t = 5, to the last
#       bit, as a flow-only `veinmorph run` of the same scene read back with h5dump.
#   tests/test_install.sh BUILDDIR SOURCEDIR VEINMORPH PC_RELOCATABLE SANITIZE
# PC_RELOCATABLE is the pkgconfig.relocatable option: when false the .pc names the real
# prefix and PKG_CONFIG_SYSROOT_DIR maps it into the DESTDIR. SANITIZE is b_sanitize:
# a sanitized library needs the consumer built with the same -fsanitize (its runtime
# must load first), the one flag added to the build line then.
set -u
builddir=$(readlink -f "$1")
srcdir=$(readlink -f "$2")
vm=$(readlink -f "$3")
relocatable=$4
sanitize=$5
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
passed=0
failed=0
ok() { passed=$((passed + 1)); }
bad() { failed=$((failed + 1)); echo "FAIL: $*" >&2; }

dest=$tmp/dest
if ! meson install -C "$builddir" --no-rebuild --destdir "$dest" --quiet >install.log 2>&1; then
    cat install.log >&2
    echo "FAIL: meson install --destdir" >&2
    exit 1
fi
pc=$(find "$dest" -name veinmorph.pc | head -1)
so=$(find "$dest" -name 'libveinmorph.so.*.*' -type f | head -1)
incdir=$(find "$dest" -type d -path '*/include/veinmorph' | head -1)
if [ -z "$pc" ] || [ -z "$so" ] || [ -z "$incdir" ]; then
    bad "install lacks veinmorph.pc ($pc), libveinmorph.so.X.Y ($so) or include/veinmorph ($incdir)"
    echo "passed $passed, failed $failed"
    exit 1
fi
libdir=$(dirname "$so")
ok
export PKG_CONFIG_PATH=$(dirname "$pc")
[ "$relocatable" = true ] || export PKG_CONFIG_SYSROOT_DIR=$dest
sanflags=()
[ "$sanitize" = none ] || sanflags=("-fsanitize=$sanitize")

# (a) Each header on its own, as the first and only include of a translation unit.
nheaders=0
for h in "$incdir"/*.h; do
    nheaders=$((nheaders + 1))
    name=veinmorph/$(basename "$h")
    if printf '#include <%s>\n' "$name" |
        cc -std=c11 -Wall -Wextra -Wpedantic -Werror -fsyntax-only -x c - \
            $(pkg-config --cflags veinmorph) 2>header.err; then
        ok
    else
        bad "$name does not compile on its own: $(head -3 header.err)"
    fi
done
[ "$nheaders" -ge 14 ] && ok || bad "only $nheaders headers installed"

# (b) Exported symbols against the VM_API declarations of the installed headers. A
# declaration's function name is the identifier before the first '(' on its VM_API line.
nm -D --defined-only "$so" | awk '{print $NF}' | sort -u >exported.txt
grep -h '^VM_API' "$incdir"/*.h | sed 's/(.*//; s/.*[ *]//' | sort -u >declared.txt
if [ "$(wc -l <declared.txt)" -lt 50 ]; then
    bad "only $(wc -l <declared.txt) VM_API declarations found in $incdir"
else
    ok
fi
if grep -v '^vm_' exported.txt >stray.txt; then
    bad "exported symbols that do not start with vm_: $(tr '\n' ' ' <stray.txt)"
else
    ok
fi
if comm -23 exported.txt declared.txt | grep . >extra.txt; then
    bad "exported but not declared VM_API in an installed header: $(tr '\n' ' ' <extra.txt)"
else
    ok
fi
if comm -13 exported.txt declared.txt | grep . >missing.txt; then
    bad "declared VM_API but not exported: $(tr '\n' ' ' <missing.txt)"
else
    ok
fi
# The soname carries the major version and the installed links lead to the file.
soname=$(objdump -p "$so" | awk '$1 == "SONAME" {print $2}')
case $soname in
libveinmorph.so.[0-9]*) [ -e "$libdir/$soname" ] && [ -e "$libdir/libveinmorph.so" ] && ok ||
    bad "links $soname / libveinmorph.so missing in $libdir" ;;
*) bad "soname '$soname' carries no version" ;;
esac

# (c) The consumer, built with pkg-config alone.
build_line="cc -std=c11 -Wall -Wextra -Werror ${sanflags[*]} $srcdir/tests/consumer/consumer.c -o consumer $(pkg-config --cflags --libs veinmorph)"
echo "$build_line"
if ! $build_line 2>cc.err; then
    bad "consumer does not build: $(cat cc.err)"
elif ! LD_LIBRARY_PATH=$libdir ./consumer >consumer.out 2>consumer.err; then
    bad "consumer failed: $(cat consumer.err)"
else
    cat consumer.out
    # It ran the installed library, not some other copy.
    if LD_LIBRARY_PATH=$libdir ldd ./consumer | grep -q "$libdir/libveinmorph.so"; then ok; else
        bad "consumer did not load $libdir/libveinmorph.so: $(LD_LIBRARY_PATH=$libdir ldd ./consumer)"
    fi
    version=$(sed -n 's/^veinmorph \([^ ]*\) (headers \([^)]*\))$/\1 \2/p' consumer.out)
    want=$("$vm" --version | head -1 | awk '{print $2}')
    [ "$version" = "$want $want" ] && ok || bad "versions '$version', the program says $want"
    # The same scene through the command line, flow only.
    printf '[mesh]\nmidline = 9\nhalf_rows = 4\n[design]\nfamily = fork\nspine = true\nrows = 0 2\n' >scene.ini
    printf '[flow]\nt_end = 5\noutput_every = 1\n[mechanics]\nenabled = false\n' >>scene.ini
    if ! "$vm" run scene.ini -o run.h5 -q 2>run.err; then
        bad "veinmorph run: $(cat run.err)"
    else
        src=$(h5dump -a /mesh/source run.h5 2>/dev/null | sed -n 's/^ *(0): *//p')
        [ -n "$src" ] || src=$(h5dump -d /mesh/source run.h5 2>/dev/null | sed -n 's/^ *(0): *//p')
        w_run=$(h5dump -m '%.17g' -d "/flow/relative_fluid[5,$src;;1,1]" run.h5 2>/dev/null |
            sed -n 's/^ *(5,[0-9]*): *//p')
        w_lib=$(sed -n 's/^w_source(t = 5) = //p' consumer.out)
        echo "veinmorph run: w at source node $src, t = 5: $w_run"
        if [ -z "$w_run" ] || [ -z "$w_lib" ]; then
            bad "no value (run '$w_run', consumer '$w_lib')"
        elif [ "$w_run" = "$w_lib" ]; then
            ok
        else
            bad "consumer w = $w_lib, veinmorph run w = $w_run"
        fi
        # Not a trivial value: the source has filled part way by t = 5.
        awk -v w="$w_lib" 'BEGIN {exit !(w > 0.01 && w < 0.999)}' && ok ||
            bad "w = $w_lib is not strictly inside (0.01, 0.999)"
    fi
fi

echo "passed $passed, failed $failed"
[ "$failed" -eq 0 ]
