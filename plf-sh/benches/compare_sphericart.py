#!/usr/bin/env python3
"""Time plf-sh's basis evaluation beside sphericart on this machine, in one run, and print ratios.

Both sides: f64, one thread, batches of 4096 unit directions (the same Fibonacci set), warm
output buffers, orders 2, 3, 4, 8, 16, 32. plf-sh is timed by its criterion bench
(`sh_basis_f64`, median); sphericart through its C API (libsphericart, shipped in the PyPI
wheel) with preallocated numpy buffers, median of repeated batches after a warm-up. sphericart
also normalises each input vector (it accepts any length); plf-sh takes unit vectors.

Usage (from the workspace root):
    pip install sphericart numpy
    python3 plf-sh/benches/compare_sphericart.py [--skip-cargo]
"""
import ctypes
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"  # before libsphericart loads its OpenMP runtime

import numpy as np  # noqa: E402

try:
    import sphericart  # noqa: E402
except ImportError:
    sys.exit("sphericart is not installed: pip install sphericart numpy")

ORDERS = [2, 3, 4, 8, 16, 32]
BATCH = 4096
ROOT = Path(__file__).resolve().parents[2]


def directions():
    golden = np.pi * (3.0 - np.sqrt(5.0))
    i = np.arange(BATCH, dtype=np.float64)
    z = 1.0 - (2.0 * i + 1.0) / BATCH
    r = np.sqrt(1.0 - z * z)
    a = golden * i
    return np.ascontiguousarray(np.stack([r * np.cos(a), r * np.sin(a), z], axis=1))


def time_ours():
    if "--skip-cargo" not in sys.argv:
        subprocess.run(
            ["cargo", "bench", "-p", "plf-sh", "--bench", "sh_basis", "--", "sh_basis_f64",
             "--warm-up-time", "1", "--measurement-time", "3"],
            cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    out = {}
    for order in ORDERS:
        est = ROOT / "target" / "criterion" / "sh_basis_f64" / str(order) / "new" / "estimates.json"
        out[order] = json.loads(est.read_text())["median"]["point_estimate"] / BATCH
    return out


def time_sphericart():
    lib = ctypes.CDLL(str(Path(sphericart.__file__).parent / "lib" / "libsphericart.so"))
    lib.sphericart_spherical_harmonics_new.restype = ctypes.c_void_p
    lib.sphericart_spherical_harmonics_new.argtypes = [ctypes.c_size_t]
    lib.sphericart_spherical_harmonics_delete.argtypes = [ctypes.c_void_p]
    dp = ctypes.POINTER(ctypes.c_double)
    lib.sphericart_spherical_harmonics_compute_array.argtypes = [
        ctypes.c_void_p, dp, ctypes.c_size_t, dp, ctypes.c_size_t]
    xyz = directions()
    out = {}
    for order in ORDERS:
        calc = lib.sphericart_spherical_harmonics_new(order)
        sph = np.zeros((BATCH, (order + 1) ** 2))
        args = (calc, xyz.ctypes.data_as(dp), xyz.size, sph.ctypes.data_as(dp), sph.size)
        for _ in range(20):
            lib.sphericart_spherical_harmonics_compute_array(*args)
        reps = max(10, int(2e8 / ((order + 1) ** 2 * BATCH)))
        samples = []
        for _ in range(15):
            t0 = time.perf_counter_ns()
            for _ in range(reps):
                lib.sphericart_spherical_harmonics_compute_array(*args)
            samples.append((time.perf_counter_ns() - t0) / reps / BATCH)
        out[order] = float(np.median(samples))
        lib.sphericart_spherical_harmonics_delete(calc)
    return out


def main():
    ours = time_ours()
    theirs = time_sphericart()
    print(f"one thread, f64, batches of {BATCH}, {os.cpu_count()} cores on this machine\n")
    print("| order | plf-sh ns/dir | sphericart ns/dir | plf-sh / sphericart |")
    print("|---:|---:|---:|---:|")
    for order in ORDERS:
        print(f"| {order} | {ours[order]:.1f} | {theirs[order]:.1f} | {ours[order] / theirs[order]:.2f} |")


if __name__ == "__main__":
    main()
