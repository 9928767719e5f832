#!/usr/bin/env python3
"""Calls out of the AVX2 batch kernels of a release binary.

Usage: tools/kernel-calls.py [BINARY]   (default target/release/plf-eval)

The batch kernels run inside functions compiled for x86-64-v3 (`pulp::x86::v3::V3::vectorize`).
A helper the compiler leaves as a call from there (a closure, `std::array::from_fn`, `map` on
an array) is compiled without AVX2 and costs a call per use; twice this has made a kernel
several times slower without changing a bit of its output. This lists every function called
from such a kernel, with how many call sites and its size in instructions, from `objdump -d`:
direct calls, and calls through the global offset table (`call *ADDR(%rip)`, how Rust calls a
function of another crate, and `memset`), resolved by the binary's dynamic relocations
(`objdump -R`).

Expected in the list: the error paths (panics, `unwrap_failed`, allocation failures, `format`),
the drivers' `#[cold]` helpers for a range's partial first and last blocks (`edge_block`,
`store`), what runs once a batch (`check_range`, `ShField::form`, an allocation and the
`memset` that fills it), and the SH recurrence above order 4, on the portable lanes by design.
Anything else, above all a helper run once a block or a point, is a kernel compiled in pieces;
`memcpy` and `memset` are what they look like only if callgrind (`tools/instr-classes.py`) or
`cg_annotate` of a probe does not find them run once a block.
"""

import collections
import re
import subprocess
import sys


def main():
    binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/plf-eval"
    asm = subprocess.run(
        ["objdump", "-d", "--no-show-raw-insn", binary],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    # The global offset table's entries: the address each holds (a function of the binary,
    # by its relocation's addend) or the symbol it is bound to.
    got = {}
    relocs = subprocess.run(
        ["objdump", "-R", binary], check=True, capture_output=True, text=True
    ).stdout
    for line in relocs.splitlines():
        parts = line.split()
        if len(parts) == 3 and re.fullmatch(r"[0-9a-f]+", parts[0]):
            offset, kind, value = int(parts[0], 16), parts[1], parts[2]
            relative = re.fullmatch(r"\*ABS\*\+0x([0-9a-f]+)", value)
            if kind == "R_X86_64_RELATIVE" and relative:
                got[offset] = int(relative.group(1), 16)
            elif kind in ("R_X86_64_GLOB_DAT", "R_X86_64_JUMP_SLOT"):
                got[offset] = value
    names = {}
    for line in asm.splitlines():
        head = re.match(r"^([0-9a-f]+) <(.+)>:$", line)
        if head:
            names[int(head.group(1), 16)] = head.group(2)
    sizes = collections.Counter()
    calls = collections.Counter()
    current = None
    for line in asm.splitlines():
        head = re.match(r"^[0-9a-f]+ <(.+)>:$", line)
        if head:
            current = head.group(1)
            continue
        if current is None or "\t" not in line:
            continue
        sizes[current] += 1
        if "vectorize" not in current or "imp_fastcall" not in current:
            continue
        call = re.search(r"\tcall\s+[0-9a-f]+ <(.+)>", line)
        if call:
            calls[call.group(1)] += 1
            continue
        # `call *0x...(%rip)        # 465440 <_DYNAMIC+0x568>`: the entry's address is in
        # the comment.
        indirect = re.search(r"\tcall\s+\*0x[0-9a-f]+\(%rip\)\s+# ([0-9a-f]+)", line)
        if indirect:
            target = got.get(int(indirect.group(1), 16))
            if isinstance(target, int):
                target = names.get(target, hex(target))
            calls[target or f"*{indirect.group(1)}"] += 1
    print("| call sites | callee's instructions | callee |")
    print("|---:|---:|---|")
    for callee, n in calls.most_common():
        name = subprocess.run(
            ["c++filt", callee], capture_output=True, text=True
        ).stdout.strip()
        print(f"| {n} | {sizes[callee]} | `{name[:140]}` |")


if __name__ == "__main__":
    main()
