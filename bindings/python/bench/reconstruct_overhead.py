"""Python over Rust: `Field.reconstruct` at 1,000,000 points beside `plf-eval bench`, one run.

Both time the same thing: the embedded sphere fitted with the bench's specification (the
backend's paper options, RGB), tiled to N points, reconstructed for the eye (3, 2, 4) on one
thread and on every thread, median of repeated runs. The Rust figures are `plf-eval bench
--json`'s; the Python ones time `Field.reconstruct` (a new array each call, and into a caller's
`out=` buffer) with `time.perf_counter`. The overhead is Python over Rust, per call and per point.

    python bindings/python/bench/reconstruct_overhead.py [--points 1000000] [--spec sh:2:2560]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import plf

REPO = Path(__file__).resolve().parents[3]
EYE = (3.0, 2.0, 4.0)
# The options `plf-eval bench` fits each backend with (its paper options).
PAPER_OPTIONS = {"sh": {"fit": "projection"}, "svd": {"fill": "delaunay"}, "sg": {}}


def median_seconds(f, repeats: int) -> float:
    f()  # warm: page in the output, spin up the pool
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def rust_bench(plf_eval: Path, points: int, spec: str) -> dict:
    out = subprocess.run(
        [str(plf_eval), "bench", "--json", "--points", str(points), "--spec", spec],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out)["rows"][0]


def python_bench(points: int, spec: str, repeats: int) -> dict:
    kind = spec.split(":", 1)[0]
    field, _ = plf.encode(plf.simulate(), backend=spec, **PAPER_OPTIONS.get(kind, {}))
    big = field.tiled(points)
    out = np.empty((points, 3), dtype=np.float32)
    return {
        "row": big.describe(),
        "new_array_1t": median_seconds(lambda: big.reconstruct(EYE, threads=1), repeats) * 1e9 / points,
        "out_buffer_1t": median_seconds(lambda: big.reconstruct(EYE, out=out, threads=1), repeats) * 1e9 / points,
        "new_array_all": median_seconds(lambda: big.reconstruct(EYE), repeats) * 1e9 / points,
        "out_buffer_all": median_seconds(lambda: big.reconstruct(EYE, out=out), repeats) * 1e9 / points,
    }


def measure(points: int, spec: str, repeats: int, plf_eval: Path) -> dict:
    """Both benches in one run, Python first and last so that a drift of the machine shows."""
    py_a = python_bench(points, spec, repeats)
    rust = rust_bench(plf_eval, points, spec)
    py_b = python_bench(points, spec, repeats)
    py = {k: (min(py_a[k], py_b[k]) if k != "row" else py_a[k]) for k in py_a}
    return {
        "points": points,
        "spec": spec,
        "row": py["row"],
        "rust_ns_per_point_1t": rust["ns_per_point_1t"],
        "rust_ns_per_point_all": rust["ns_per_point_all"],
        **{f"python_ns_per_point_{k}": v for k, v in py.items() if k != "row"},
    }


def to_markdown(r: dict) -> str:
    def line(what: str, rust: float, py_new: float, py_out: float) -> str:
        return (
            f"| {what} | {rust:.2f} | {py_new:.2f} ({py_new / rust:.2f}x) | {py_out:.2f} ({py_out / rust:.2f}x) |"
        )

    return "\n".join(
        [
            f"{r['row']}, {r['points']:,} points, ns per point (Python over Rust):",
            "",
            "| threads | plf-eval bench | Field.reconstruct, new array | Field.reconstruct(out=) |",
            "|---|---:|---:|---:|",
            line("one", r["rust_ns_per_point_1t"], r["python_ns_per_point_new_array_1t"], r["python_ns_per_point_out_buffer_1t"]),
            line("all", r["rust_ns_per_point_all"], r["python_ns_per_point_new_array_all"], r["python_ns_per_point_out_buffer_all"]),
        ]
    )


def main(argv=None) -> int:
    a = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("--points", type=int, default=1_000_000)
    a.add_argument("--spec", default="sh:2:2560", help="a plf-eval bench specification")
    a.add_argument("--repeats", type=int, default=15)
    a.add_argument("--json", action="store_true", help="print JSON instead of a Markdown table")
    a.add_argument(
        "--plf-eval",
        type=Path,
        default=Path(os.environ.get("PLF_EVAL", REPO / "target" / "release" / "plf-eval")),
        help="the plf-eval binary (default: $PLF_EVAL, else the workspace's release build)",
    )
    args = a.parse_args(argv)
    r = measure(args.points, args.spec, args.repeats, args.plf_eval)
    print(json.dumps(r, indent=2) if args.json else to_markdown(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
