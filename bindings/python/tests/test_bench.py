"""The Python-over-Rust overhead bench runs at 1,000,000 points and reports (no time is asserted:
speed is what the bench measures, not what a test decides)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import plf

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import reconstruct_overhead  # noqa: E402

from conftest import plf_eval_binary  # noqa: E402


def test_the_overhead_bench_runs_at_a_million_points_beside_plf_eval_bench(capsys):
    r = reconstruct_overhead.measure(1_000_000, "sh:2:2560", repeats=5, plf_eval=plf_eval_binary())
    figures = [v for k, v in r.items() if k.endswith(("_1t", "_all"))]
    assert len(figures) == 6 and all(math.isfinite(v) and v > 0 for v in figures)
    assert "sh L=2" in r["row"] and r["points"] == 1_000_000
    with capsys.disabled():
        print("\n" + reconstruct_overhead.to_markdown(r))


def test_a_tiled_field_repeats_the_colours_of_its_points_under_the_same_eye():
    field, _ = plf.encode(plf.simulate(), backend="sh:2:2560")
    big = field.tiled(3 * len(field) + 5)
    assert len(big) == 3 * len(field) + 5
    np.testing.assert_array_equal(big.normals[len(field) : 2 * len(field)], field.normals)
    # Positions move by 1e-4 per copy: the view directions, and so the colours, barely change.
    c = big.reconstruct((3.0, 2.0, 4.0))
    np.testing.assert_allclose(c[len(field) : 2 * len(field)], field.reconstruct((3.0, 2.0, 4.0)), atol=1e-3)


def test_the_readme_example_runs_on_a_simulated_capture(dataset, tmp_path, capsys):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    import psnr_per_view

    psnr_per_view.main([str(dataset), "-o", str(tmp_path)])
    out = capsys.readouterr().out
    assert "sh:3:2560" in out and "sg:2 q8" in out and "exported" in out
    assert (tmp_path / "best_3dgs.ply").read_bytes().startswith(b"ply")
    assert plf.read(tmp_path / "sh_3_2560.plf").kind == "sh"
