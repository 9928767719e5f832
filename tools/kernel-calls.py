#!/usr/bin/env python3
"""Calls out of the AVX2 batch kernels of a release binary.

Usage: tools/kernel-calls.py [BINARY]   (default target/release/plf-eval)

The batch kernels run inside functions compiled for x86-64-v3 (`pulp::x86::v3::V3::vectorize`).
A helper the compiler leaves as a call from there (a closure, `std::array::from_fn`, `map` on
an array) is compiled without AVX2 and costs a call per use; twice this has made a kernel
several times slower without changing a bit of its output. This lists every function called
from such a kernel, with how many call sites and its size in instructions, from `objdump -d`.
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
        call = re.search(r"\tcall\s+[0-9a-f]+ <(.+)>", line)
        if call and "vectorize" in current and "imp_fastcall" in current:
            calls[call.group(1)] += 1
    print("| call sites | callee's instructions | callee |")
    print("|---:|---:|---|")
    for callee, n in calls.most_common():
        name = subprocess.run(
            ["c++filt", callee], capture_output=True, text=True
        ).stdout.strip()
        print(f"| {n} | {sizes[callee]} | `{name[:140]}` |")


if __name__ == "__main__":
    main()
