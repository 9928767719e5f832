"""Sharded encoding on this machine: wall time and peak memory per worker against the shard
count, beside the unsharded `plf-eval encode`, and the merge's cost, in one run.

    python bindings/python/bench/shard_scale.py [--points 200000] [--backend sh:3:2560]

The scene is the embedded sphere's file with --points points (144 cameras). Each shard count
runs on a LocalCluster of two single-threaded worker processes (this machine has two cores:
more shards than cores adds scheduling, not parallelism); the unsharded encode uses both cores
through its own thread pool.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]


def main(argv=None) -> int:
    a = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("--points", type=int, default=200_000)
    a.add_argument("--backend", default="sh:3:2560")
    a.add_argument("--shards", default="1,2,4,8")
    a.add_argument("--plf-eval", type=Path, default=Path(os.environ.get("PLF_EVAL", REPO / "target/release/plf-eval")))
    args = a.parse_args(argv)
    import distributed

    import plf.distributed

    tmp = Path(tempfile.mkdtemp(prefix="plf-shard-scale-"))
    text = (REPO / "scenes/sphere.toml").read_text()
    scene = tmp / "sphere.toml"
    scene.write_text(re.sub(r"(?m)^points = \d+$", f"points = {args.points}", text, count=1))

    t = time.perf_counter()
    subprocess.run([str(args.plf_eval), "encode", str(scene), "--backend", args.backend, "--quiet",
                    "-o", str(tmp / "whole.plf")], check=True)
    whole_s = time.perf_counter() - t
    whole_rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
    print(f"{args.points:,} points, {args.backend}, {os.cpu_count()} cores\n")
    print("| shards | encode wall s | merge s | peak RSS per worker MiB | identical to unsharded |")
    print("|---:|---:|---:|---:|---|")
    print(f"| unsharded `plf-eval encode` | {whole_s:.2f} | - | {whole_rss / 2**20:.0f} (the process) | - |")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        for n in map(int, args.shards.split(",")):
            client.restart()
            out = tmp / f"sharded_{n}.plf"
            r = plf.distributed.encode(str(scene), args.backend, shards=n, client=client, output=str(out), progress=False)
            peak = max(s["peak_rss_bytes"] for s in r["shards"])
            same = out.read_bytes() == (tmp / "whole.plf").read_bytes()
            print(f"| {n} | {r['encode_seconds']:.2f} | {r['merge_seconds']:.2f} | {peak / 2**20:.0f} | {'yes' if same else 'NO'} |")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
