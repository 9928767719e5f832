#!/usr/bin/env python3
"""Instructions a point of a batch kernel, by how often each instruction runs.

Usage: tools/instr-classes.py BEFORE.out AFTER.out POINTS

BEFORE.out and AFTER.out are `valgrind --tool=callgrind --dump-instr=yes` outputs of one
probe run with no rounds and with some (for example `svd_probe q8 0 sparse` and `svd_probe
q8 2 sparse`), POINTS the points the extra rounds reconstructed (2 rounds of 10 batches of
4,096 points: 81920). Each instruction's extra count over POINTS is how often it runs a
point: 1/8 for work done once per block of eight, the share of ranked points for work done
once per such point, and so on. The instructions are grouped by that rate (to two decimals)
and each group printed with its mean rate, its instructions a point, and its instructions
each time it runs (the distinct instructions in it: each runs once a time).
"""

import collections
import sys


def self_costs(path):
    """Self cost (Ir) per (object, instruction address) of a callgrind output with
    --dump-instr=yes: the object too, since a shared library's addresses overlap the
    program's."""
    cost = collections.Counter()
    names = None
    pos = []
    after_calls = False
    objects = {}
    obj = ""
    with open(path) as f:
        for line in f:
            line = line.rstrip("\n")
            if line.startswith(("ob=", "cob=")):
                # "ob=(n) name" defines object n, "ob=(n)" refers to it again; "cob=" names
                # a called function's object (and may be where it is first defined).
                called, rest = line.startswith("cob="), line.partition("=")[2]
                ref, _, name = rest.partition(" ")
                if name:
                    objects[ref] = name
                if not called:
                    obj = objects.get(ref, ref)
                continue
            if line.startswith("positions:"):
                names = line.split()[1:]
                pos = [0] * len(names)
                continue
            if line.startswith("calls="):
                # The next cost line is the call's inclusive cost, not the caller's own.
                after_calls = True
                continue
            if not line or not (line[0].isdigit() or line[0] in "+-*"):
                continue
            if names is None:
                sys.exit(f"{path}: no 'positions:' line (run callgrind with --dump-instr=yes)")
            parts = line.split()
            new = []
            for i, p in enumerate(parts[: len(names)]):
                if p == "*":
                    new.append(pos[i])
                elif p[0] in "+-":
                    new.append(pos[i] + int(p, 0))
                else:
                    new.append(int(p, 0))
            pos = new
            count = int(parts[len(names)]) if len(parts) > len(names) else 0
            if after_calls:
                after_calls = False
                continue
            cost[(obj, pos[0])] += count
    return cost


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    before, after, points = self_costs(sys.argv[1]), self_costs(sys.argv[2]), float(sys.argv[3])
    groups = collections.defaultdict(lambda: [0.0, 0, collections.Counter()])
    for (obj, addr), count in after.items():
        rate = (count - before.get((obj, addr), 0)) / points
        if rate < 0.005:
            continue
        g = groups[round(rate, 2)]
        g[0] += rate
        g[1] += 1
        g[2][obj.rsplit("/", 1)[-1]] += 1
    total = sum(g[0] for g in groups.values())
    print("| runs a point | instructions a point | instructions a run | object |")
    print("|---:|---:|---:|---|")
    for per_point, distinct, objs in sorted(groups.values(), key=lambda g: -g[0]):
        names = ", ".join(name for name, _ in objs.most_common())
        print(f"| {per_point / distinct:.3f} | {per_point:.1f} | {distinct} | {names} |")
    print(f"| all | {total:.1f} | | |")


if __name__ == "__main__":
    main()
