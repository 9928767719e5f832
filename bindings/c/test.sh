#!/usr/bin/env bash
# The C ABI as a C or C++ renderer uses it: the examples built with the system compilers
# against include/plf.h and the static (and the shared) library, run against fields the CLI
# wrote, their colours compared with `plf-eval reconstruct` to the bit, every error path
# exercised, and the C programs run under valgrind (no leak, no invalid access).
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -p plf-capi -p plf-eval
lib=target/release
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cflags=(-std=c99 -Wall -Wextra -Werror -Ibindings/c/include)
libs=("$lib/libplf_capi.a" -lpthread -ldl -lm)
cc "${cflags[@]}" bindings/c/examples/reconstruct.c "${libs[@]}" -o "$work/reconstruct"
cc "${cflags[@]}" bindings/c/examples/errors.c "${libs[@]}" -o "$work/errors"
c++ -std=c++17 -Wall -Wextra -Werror -Ibindings/c/include bindings/c/examples/reconstruct.cpp "${libs[@]}" -o "$work/reconstruct_cpp"
cc "${cflags[@]}" bindings/c/examples/reconstruct.c -L"$lib" -lplf_capi -o "$work/reconstruct_shared"

plf=target/release/plf-eval
$plf encode scenes/sphere.toml --backend sh:3:2560 -o "$work/sh.plf" --quiet 2> /dev/null
$plf encode scenes/sphere.toml --backend svd:30x30:20% --color yiq -o "$work/svd.plf" --quiet 2> /dev/null
$plf encode scenes/sphere.toml --backend sg:2 -O quantize=q8 --points compact --compress zstd -o "$work/sg.plf" --quiet 2> /dev/null

# The data of a .npy file the CLI wrote (its header is padded to a multiple of 64 bytes).
npy_data() { python3 -c 'import sys; b=open(sys.argv[1],"rb").read(); h=10+int.from_bytes(b[8:10],"little"); sys.stdout.buffer.write(b[h:])' "$1"; }

for f in sh svd sg; do
    for eye in "4 1 2" "-3 3 1" "0.2 -5 0.4"; do
        read -r x y z <<< "$eye"
        $plf reconstruct "$work/$f.plf" --eye "$x,$y,$z" -o "$work/want.npy" 2> /dev/null
        npy_data "$work/want.npy" > "$work/want.f32"
        for threads in 0 1 2; do
            "$work/reconstruct" "$work/$f.plf" "$x" "$y" "$z" "$work/c.f32" "$threads" > /dev/null
            cmp "$work/c.f32" "$work/want.f32"
        done
        "$work/reconstruct_cpp" "$work/$f.plf" "$x" "$y" "$z" "$work/cpp.f32" > /dev/null
        cmp "$work/cpp.f32" "$work/want.f32"
        LD_LIBRARY_PATH="$lib" "$work/reconstruct_shared" "$work/$f.plf" "$x" "$y" "$z" "$work/so.f32" > /dev/null
        cmp "$work/so.f32" "$work/want.f32"
    done
    echo "ok - $f: the C, C++ and shared-library colours equal plf-eval reconstruct's to the bit"
done

# Damaged inputs: truncated, a bit flipped.
head -c 5000 "$work/sh.plf" > "$work/truncated.plf"
python3 -c 'import sys; b=bytearray(open(sys.argv[1],"rb").read()); b[len(b)//2]^=8; open(sys.argv[2],"wb").write(b)' "$work/sh.plf" "$work/damaged.plf"
"$work/errors" "$work/truncated.plf" "$work/damaged.plf" "$work/sh.plf"

if command -v valgrind > /dev/null; then
    vg=(valgrind --quiet --error-exitcode=1 --leak-check=full --show-leak-kinds=definite,indirect --errors-for-leak-kinds=definite,indirect)
    "${vg[@]}" "$work/reconstruct" "$work/sh.plf" 4 1 2 "$work/v.f32" 1 > /dev/null
    "${vg[@]}" "$work/reconstruct" "$work/sg.plf" 4 1 2 "$work/v.f32" 0 > /dev/null
    "${vg[@]}" "$work/errors" "$work/truncated.plf" "$work/damaged.plf" "$work/svd.plf" > /dev/null
    echo "ok - valgrind: no invalid access and no leak in open, reconstruct and every error path"
else
    echo "!!!!!!!! valgrind not found: the C examples ran without it !!!!!!!!"
fi
echo "C ABI tests passed"
