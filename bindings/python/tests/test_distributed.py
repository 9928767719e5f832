"""plf.distributed on a LocalCluster of worker processes: the merged file equals the CLI's
unsharded encode byte for byte, also when a worker is killed while shards run, and a worker's
memory follows its shard, not the input."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed", reason="plf.distributed needs Dask (tools/test installs it)")

import plf.distributed  # noqa: E402

from conftest import REPO, SPHERE, plf_eval_binary, run_cli  # noqa: E402


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def big_sphere(tmp: Path, points: int) -> Path:
    """The sphere scene with more points (the same cameras and lights)."""
    text = SPHERE.read_text()
    changed = re.sub(r"(?m)^points = \d+$", f"points = {points}", text, count=1)
    assert changed != text
    path = tmp / f"sphere_{points}.toml"
    path.write_text(changed)
    return path


@pytest.mark.parametrize(
    "backend,options,cli",
    [
        ("sh:4:2560", {}, []),
        ("svd:20x20:20%", {"color": "yiq"}, ["--color", "yiq"]),
        ("sg:2", {"quantize": "q8", "budget": "auto:0.5"}, ["-O", "quantize=q8,budget=auto:0.5"]),
    ],
)
def test_a_dask_encode_writes_the_cli_file_byte_for_byte(client, tmp_path, backend, options, cli):
    out = tmp_path / "dask.plf"
    r = plf.distributed.encode(str(SPHERE), backend, shards=5, client=client, output=str(out), progress=False, **options)
    run_cli("encode", SPHERE, "--backend", backend, *cli, "-o", tmp_path / "cli.plf", "--quiet")
    assert out.read_bytes() == (tmp_path / "cli.plf").read_bytes()
    assert r["points"] == 4902 and len(r["shards"]) == 5
    assert [s["start"] for s in r["shards"]] == sorted(s["start"] for s in r["shards"])
    assert not list(tmp_path.glob(".plf-parts-*")), "the parts folder was left behind"


def test_a_worker_killed_while_shards_run_still_gives_the_byte_identical_file(client, tmp_path):
    scene = big_sphere(tmp_path, 60_000)
    out = tmp_path / "dask.plf"
    result = {}

    def run():
        try:
            result["report"] = plf.distributed.encode(
                str(scene), "sh:3:2560", shards=12, client=client, output=str(out), progress=False
            )
        except Exception as e:  # noqa: BLE001 - reported below
            result["error"] = e

    t = threading.Thread(target=run)
    t.start()
    # Wait until a worker is running a shard, then kill its process outright.
    pids = client.run(os.getpid)
    killed = None
    deadline = time.time() + 120
    while killed is None and time.time() < deadline and t.is_alive():
        busy = [w for w, tasks in client.processing().items() if tasks]
        if busy:
            killed = pids[busy[0]]
            os.kill(killed, signal.SIGKILL)
        else:
            time.sleep(0.05)
    t.join(timeout=600)
    assert killed is not None, "no shard was seen running"
    assert "error" not in result, result.get("error")
    # The nanny restarted the worker and the scheduler ran its shard again: every shard is there.
    assert sorted(s["index"] for s in result["report"]["shards"]) == list(range(12))
    run_cli("encode", scene, "--backend", "sh:3:2560", "-o", tmp_path / "cli.plf", "--quiet")
    assert out.read_bytes() == (tmp_path / "cli.plf").read_bytes()


def test_a_hundred_shards_keep_each_workers_memory_to_its_shard(client, tmp_path):
    points = 200_000
    scene = big_sphere(tmp_path, points)
    # What one encode of the whole input holds at once (one chunk of every point).
    cmd = [str(plf_eval_binary()), "encode", str(scene), "--backend", "sh:2:2560", "--quiet",
           "--chunk-points", str(points), "-o", str(tmp_path / "whole.plf")]
    whole = subprocess.run(["/usr/bin/env", "python3", "-c", (
        "import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True); "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024)"), *cmd],
        check=True, capture_output=True, text=True)
    whole_peak = int(whole.stdout.strip())
    client.restart()
    idle = max(client.run(lambda: plf.distributed._peak_rss()).values())
    r = plf.distributed.encode(str(scene), "sh:2:2560", shards=100, client=client,
                               output=str(tmp_path / "dask.plf"), progress=False)
    assert r["points"] == points and len(r["shards"]) == 100
    peak = max(s["peak_rss_bytes"] for s in r["shards"])
    growth = peak - idle
    print(f"\nwhole encode peak {whole_peak / 2**20:.0f} MiB; worker idle {idle / 2**20:.0f} MiB, "
          f"peak over 100 shards {peak / 2**20:.0f} MiB")
    # A shard's samples are a hundredth of the whole's; what a worker holds beyond its idle
    # size stays far below what the whole encode held.
    assert growth < 0.35 * whole_peak, (growth, whole_peak)
    assert (tmp_path / "dask.plf").read_bytes() == (tmp_path / "whole.plf").read_bytes()
