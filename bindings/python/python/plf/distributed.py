"""Sharded encoding on a Dask cluster: one task per shard of the input's points, merged into
the ``.plf`` file one ``plf-eval encode`` of the whole input writes, byte for byte.

    >>> import plf.distributed
    >>> report = plf.distributed.encode("scenes/bunny.toml", "sh:4:2560", shards=16,
    ...                                 output="bunny.plf")

Without a ``client``, a ``LocalCluster`` of worker processes on this machine runs the shards.
With one (``dask.distributed.Client`` of a Slurm, PBS or Kubernetes cluster through
dask-jobqueue or dask-kubernetes), the input, the parts folder and the output must be on a
file system every worker and this process see under the same paths (the input's path, as
given, is recorded in the field's source). Each shard is the work of ``plf-eval encode
--shard I/N``; a shard that fails (a worker killed, a machine lost) is run again by Dask, up
to ``retries`` times, and gives the same part wherever it runs, so the merged file does not
depend on where or how often the shards ran.

Needs the ``distributed`` package (``pip install "dask[distributed]"``).
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any, Optional

from . import _option, _plf

__all__ = ["encode", "encode_shard"]


def encode_shard(
    input: Optional[str],
    backend: str,
    options: list,
    index: int,
    shards: int,
    part: str,
    color_space: str = "display",
    chunk_points: int = 65536,
    no_manifest: bool = False,
    allow_outside: bool = False,
    orient_normals: bool = False,
) -> dict:
    """Encode shard ``index`` of ``shards`` of ``input`` into the part file ``part`` (what
    ``plf-eval encode INPUT --shard index/shards -o part`` does); the task each Dask worker
    runs. Returns the shard's figures and the worker's peak memory (``peak_rss_bytes``)."""
    r = _plf.encode_shard(
        input, backend, options, int(index), int(shards), str(part), color_space,
        int(chunk_points), bool(no_manifest), bool(allow_outside), bool(orient_normals),
    )
    r["peak_rss_bytes"] = _peak_rss()
    r["pid"] = os.getpid()
    return r


def _peak_rss() -> Optional[int]:
    try:
        import resource

        kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return int(kb) * (1 if sys.platform == "darwin" else 1024)
    except (ImportError, OSError):
        return None


def encode(
    input: Optional[str],
    backend: str = "sh:4:2560",
    shards: int = 8,
    client: Any = None,
    output: Optional[str] = None,
    *,
    parts_dir: Optional[str] = None,
    keep_parts: bool = False,
    retries: int = 3,
    color_space: str = "display",
    color: Optional[str] = None,
    plan: Optional[str] = None,
    chunk_points: int = 65536,
    no_manifest: bool = False,
    allow_outside: bool = False,
    orient_normals: bool = False,
    points: str = "f32",
    compress: str = "none",
    progress: bool = True,
    **options: Any,
) -> dict:
    """Encode ``input`` (a scene ``.toml``, a dataset folder, a samples ``.plfs``; ``None``: the
    embedded sphere) with ``backend`` in ``shards`` shards on a Dask cluster, and merge them
    into ``output`` (a ``.plf`` file; ``points`` and ``compress`` lay it out as ``plf-eval
    merge`` does).

    ``options`` are the backend's (``quantize="q8"``, ...), ``color`` and ``plan`` the colour
    model, as for :func:`plf.encode`; ``no_manifest``, ``allow_outside`` and ``orient_normals``
    read a dataset as :func:`plf.capture` does. Parts are written to ``parts_dir`` (default: a new folder
    beside ``output``, removed afterwards unless ``keep_parts``). ``client`` is a
    ``dask.distributed.Client``; without one a ``LocalCluster`` of
    ``min(shards, cpu_count)`` single-threaded worker processes is started and closed.

    Returns a report: the merged field's figures (points, samples, bytes, ...), ``shards``
    (one dict per shard, from the run that succeeded: range, samples, seconds, the worker's pid
    and peak memory), ``encode_seconds`` (the shards, wall clock) and ``merge_seconds``.

    Raises the first shard's error once its retries are spent, and the merge's error (naming
    the part) if the parts disagree.
    """
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as e:  # pragma: no cover - the message is the point
        raise ImportError('plf.distributed needs Dask: pip install "dask[distributed]"') from e
    if output is None:
        raise ValueError("output: the .plf file to write")
    if int(shards) < 1:
        raise ValueError(f"shards: at least 1, got {shards}")
    shards = int(shards)
    opts = [(k, _option(k, v)) for k, v in options.items()]
    if color is not None:
        opts.append(("color", color))
    if plan is not None:
        opts.append(("plan", plan))
    out = Path(output)
    made_dir = parts_dir is None
    pdir = Path(parts_dir) if parts_dir else Path(tempfile.mkdtemp(prefix=".plf-parts-", dir=out.parent or "."))
    pdir.mkdir(parents=True, exist_ok=True)
    token = uuid.uuid4().hex[:8]
    part_paths = [str(pdir / f"shard-{i:05d}-of-{shards:05d}.plfpart") for i in range(shards)]

    own = client is None
    cluster = None
    if own:
        cluster = LocalCluster(
            n_workers=min(shards, os.cpu_count() or 1), threads_per_worker=1, processes=True,
            dashboard_address=None,
        )
        client = Client(cluster)
    try:
        t0 = time.perf_counter()
        futures = [
            client.submit(
                encode_shard, input, backend, opts, i, shards, part_paths[i], color_space,
                chunk_points, no_manifest, allow_outside, orient_normals,
                key=f"plf-shard-{token}-{i}", retries=retries, pure=False,
            )
            for i in range(shards)
        ]
        results = [None] * shards
        done = 0
        for fut in as_completed(futures):
            r = fut.result()
            results[r["index"]] = r
            done += 1
            if progress:
                _bar(done, shards, t0)
        if progress:
            print(file=sys.stderr)
        encode_s = time.perf_counter() - t0
        report = _plf.merge(part_paths, str(out), points, compress)
        report["shards"] = results
        report["encode_seconds"] = encode_s
        report["merge_seconds"] = report.pop("seconds")
        return report
    finally:
        if own:
            client.close()
            cluster.close()
        if not keep_parts:
            for p in part_paths:
                try:
                    os.remove(p)
                except FileNotFoundError:
                    pass
            if made_dir:
                shutil.rmtree(pdir, ignore_errors=True)


def _bar(done: int, total: int, t0: float) -> None:
    width = 30
    full = int(width * done / total)
    print(
        f"\rencode shards [{'#' * full}{'.' * (width - full)}] {done}/{total} {time.perf_counter() - t0:.1f} s",
        end="", file=sys.stderr, flush=True,
    )

