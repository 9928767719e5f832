"""The plf package against the library's own command line: the same files, the same bits."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import plf

from conftest import REPO, SPHERE, run_cli

EYES = [(4.0, 1.0, 2.0), (-3.0, 3.0, 1.0), (0.3, -5.0, 0.2)]


def bits(a: np.ndarray) -> np.ndarray:
    """The float32 values as their bit patterns, so that equality is to the bit (and NaN-safe)."""
    assert a.dtype == np.float32
    return np.ascontiguousarray(a).view(np.uint32)


# --- Reading files the CLI wrote ------------------------------------------------------------


@pytest.mark.parametrize(
    "name", ["sh", "sh_q8_compact_zstd", "svd", "svd_yiq_bilinear", "sg", "sg_q8"]
)
def test_reconstruct_of_a_cli_file_equals_plf_eval_reconstruct_to_the_bit(cli_fields, tmp_path, name):
    path = cli_fields[name]
    field = plf.read(path)
    assert field.kind == name.split("_")[0]
    for k, eye in enumerate(EYES):
        out = tmp_path / f"{name}_{k}.npy"
        run_cli("reconstruct", path, "--eye", ",".join(map(str, eye)), "-o", out)
        want = np.load(out)
        assert want.shape == (len(field), 3) and want.dtype == np.float32
        got = field.reconstruct(eye)
        np.testing.assert_array_equal(bits(got), bits(want))
        # The calling thread, two threads, a caller's buffer: the same bits.
        np.testing.assert_array_equal(bits(field.reconstruct(eye, threads=1)), bits(want))
        np.testing.assert_array_equal(bits(field.reconstruct(eye, threads=2)), bits(want))
        buf = np.full((len(field), 3), np.nan, dtype=np.float32)
        assert field.reconstruct(np.array(eye), out=buf) is None
        np.testing.assert_array_equal(bits(buf), bits(want))


def test_the_cli_csv_output_reads_back_to_the_same_float32_bits(cli_fields, tmp_path):
    path = cli_fields["sh"]
    run_cli("reconstruct", path, "--eye", "4,1,2", "-o", tmp_path / "c.csv")
    csv = np.loadtxt(tmp_path / "c.csv", delimiter=",", skiprows=1, dtype=np.float32)
    np.testing.assert_array_equal(bits(csv), bits(plf.read(path).reconstruct(EYES[0])))


def test_a_field_reports_its_points_kind_and_size(cli_fields):
    path = cli_fields["sh"]
    field = plf.read(path)
    assert len(field) == 4902
    assert field.positions.shape == (4902, 3) and field.positions.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(field.normals, axis=1), 1.0, atol=1e-6)
    assert field.nbytes == path.stat().st_size
    assert 0 < field.payload_nbytes < field.nbytes
    assert field.encoding == "display"
    assert "sh L=3" in field.describe() and "sh L=3" in repr(field)
    assert "sphere" in field.source
    assert [c["channel"] for c in field.channels()] == ["R", "G", "B"]
    assert all(c["order"] == 3.0 for c in field.channels())


def test_reconstruct_many_and_indices_agree_with_reconstruct(cli_fields):
    field = plf.read(cli_fields["svd"])
    many = field.reconstruct_many(np.array(EYES, dtype=np.float32))
    assert many.shape == (len(EYES), len(field), 3)
    for k, eye in enumerate(EYES):
        np.testing.assert_array_equal(bits(many[k]), bits(field.reconstruct(eye)))
    idx = np.array([0, 17, 4901, 17], dtype=np.uint32)
    np.testing.assert_array_equal(
        bits(field.reconstruct_indices(idx, EYES[1])), bits(field.reconstruct(EYES[1])[idx])
    )


def test_a_field_written_from_python_reads_back_with_the_same_colours(cli_fields, tmp_path):
    field = plf.read(cli_fields["sg"])
    field.write(tmp_path / "a.plf")
    assert (tmp_path / "a.plf").read_bytes() == cli_fields["sg"].read_bytes()
    field.write(str(tmp_path / "b.plf"), points="compact", compress="zstd")
    again = plf.read(tmp_path / "b.plf")
    assert (tmp_path / "b.plf").stat().st_size < (tmp_path / "a.plf").stat().st_size
    # Compact points move positions by at most their quantisation step: colours stay close.
    np.testing.assert_allclose(again.reconstruct(EYES[0]), field.reconstruct(EYES[0]), atol=2e-3)
    with pytest.raises(ValueError, match="points"):
        field.write(tmp_path / "c.plf", points="f16")
    with pytest.raises(ValueError, match="compress"):
        field.write(tmp_path / "c.plf", compress="gzip")
    with pytest.raises(ValueError, match="order"):
        field.write(tmp_path / "c.plf", order="hilbert")
    assert not (tmp_path / "c.plf").exists()


def test_a_morton_ordered_write_moves_each_point_with_its_colours(cli_fields, tmp_path):
    for name in ("sh", "sg"):
        field = plf.read(cli_fields[name])
        field.write(tmp_path / "m.plf", order="morton")
        moved = plf.read(tmp_path / "m.plf")
        # The same points, in another order: match them by position (the sphere's are distinct).
        a, b = field.positions, moved.positions
        ia, ib = np.lexsort(a.T), np.lexsort(b.T)
        assert not np.array_equal(a, b)
        np.testing.assert_array_equal(a[ia], b[ib])
        np.testing.assert_array_equal(field.normals[ia], moved.normals[ib])
        for eye in EYES:
            assert np.array_equal(bits(field.reconstruct(eye)[ia]), bits(moved.reconstruct(eye)[ib]))


def test_export_3dgs_writes_the_same_ply_as_plf_eval_export(cli_fields, tmp_path):
    for name, method in (("sh", "exact"), ("sg", "refitted")):
        field = plf.read(cli_fields[name])
        r = field.export_3dgs(tmp_path / f"{name}.ply")
        assert r["gaussians"] == len(field) and r["method"] == method
        if method == "refitted":
            assert r["rms"] >= 0.0 and r["reason"]
        run_cli("export", cli_fields[name], "--format", "3dgs", "-o", tmp_path / f"{name}_cli.ply")
        assert (tmp_path / f"{name}.ply").read_bytes() == (tmp_path / f"{name}_cli.ply").read_bytes()


# --- Encoding: the same samples give the same file -------------------------------------------


@pytest.mark.parametrize(
    "backend,cli_args,kwargs",
    [
        ("sh:4:2560", [], {}),
        ("sh:4:2560", ["-O", "quantize=q8,budget=auto:0.5"], {"quantize": "q8", "budget": "auto:0.5"}),
        ("svd:40x40:20%", ["--color", "yiq"], {"color": "yiq"}),
        ("sg:2", ["--plan", "R:2,G:2,B:1"], {"plan": "R:2,G:2,B:1"}),
        # A specification with its options, as a matrix row's `spec` writes it.
        ("sg:2 quantize=q8,color=yiq", [], {}),
    ],
)
def test_encode_of_captured_samples_writes_the_cli_file_byte_for_byte(
    dataset, tmp_path, backend, cli_args, kwargs
):
    # The CLI: capture the dataset into a samples file, encode that.
    rel = os.path.relpath(dataset, REPO)
    samples = tmp_path / "s.plfs"
    run_cli("capture", rel, "-o", samples)
    run_cli("encode", samples, "--backend", backend, *cli_args, "-o", tmp_path / "cli.plf", "--quiet")
    # Python: capture the same folder (named the same way), encode the arrays.
    cwd = os.getcwd()
    try:
        os.chdir(REPO)
        cap = plf.capture(rel)
    finally:
        os.chdir(cwd)
    assert cap["source"] == f"dataset {rel} (train)"
    field, report = plf.encode(cap, backend=backend, **kwargs)
    assert report["points"] == len(field) == cap["positions"].shape[0]
    assert report["samples"] == cap["directions"].shape[0]
    field.write(tmp_path / "py.plf")
    assert (tmp_path / "py.plf").read_bytes() == (tmp_path / "cli.plf").read_bytes()


def test_encode_of_a_simulated_scene_matches_the_cli_to_rounding(tmp_path):
    # The simulator's sample set holds unit directions; plf.encode normalises the directions it
    # is given again, which can move a component by one unit in the last place, so the fit
    # agrees with `plf-eval encode SCENE` to rounding rather than to the bit (a capture or a
    # samples file is the path that is bit for bit, above).
    run_cli("encode", "scenes/sphere.toml", "--backend", "sh:3:2560", "-o", tmp_path / "cli.plf", "--quiet")
    cwd = os.getcwd()
    try:
        os.chdir(REPO)
        sim = plf.simulate("scenes/sphere.toml")
    finally:
        os.chdir(cwd)
    assert sim["source"] == "scene sphere (scenes/sphere.toml)"
    field, _ = plf.encode(sim, backend="sh:3:2560")
    cli = plf.read(tmp_path / "cli.plf")
    assert field.source == cli.source and field.describe() == cli.describe()
    assert field.nbytes == cli.nbytes
    np.testing.assert_array_equal(bits(field.positions), bits(cli.positions))
    for eye in EYES:
        np.testing.assert_allclose(field.reconstruct(eye), cli.reconstruct(eye), rtol=0, atol=1e-5)


def test_a_capture_carries_views_eyes_and_its_report(dataset):
    cap = plf.capture(dataset)
    s = cap["directions"].shape[0]
    assert cap["views"].shape == (s,) and cap["views"].dtype == np.uint32
    assert cap["eyes"].shape[1] == 3 and cap["views"].max() < cap["eyes"].shape[0]
    assert cap["report"]["samples"] == s
    assert cap["offsets"][-1] == s and cap["offsets"].dtype == np.uint64
    # The direction of every sample points at the camera it came from.
    i = int(np.searchsorted(cap["offsets"], s // 2, side="right")) - 1
    k = int(cap["offsets"][i])
    to_eye = cap["eyes"][cap["views"][k]] - cap["positions"][i]
    np.testing.assert_allclose(to_eye / np.linalg.norm(to_eye), cap["directions"][k], atol=1e-5)
    truth = plf.capture(dataset, "test", truth=True)
    assert truth["source"].endswith("(test)")
    assert "orientation" not in cap["report"]
    # Oriented toward the training cameras: a simulated dataset's normals are right already.
    oriented = plf.capture(dataset, orient_normals=True)
    o = oriented["report"]["orientation"]
    assert o["points"] == cap["positions"].shape[0] and o["flipped"] <= o["points"] // 100


def test_encode_takes_plain_arrays_of_any_real_dtype_and_layout():
    sim = plf.simulate()
    want, _ = plf.encode(sim, backend="sh:2:2560")
    arrays = [sim[k] for k in ("positions", "normals", "offsets", "directions", "colours")]
    p, n, o, d, c = arrays
    # float64, Fortran order, a strided view, int32 offsets: converted, the same field.
    got, _ = plf.encode(
        p.astype(np.float64),
        np.asfortranarray(n),
        o.astype(np.int32),
        np.repeat(d, 2, axis=0)[::2],
        c.tolist(),
        backend="sh:2:2560",
        source=sim["source"],
    )
    np.testing.assert_array_equal(bits(got.reconstruct(EYES[0])), bits(want.reconstruct(EYES[0])))


def test_linear_input_colours_are_converted_to_the_fields_values():
    lin = plf.simulate(encoding="linear")
    disp = plf.simulate()
    assert lin["encoding"] == "linear"
    a, _ = plf.encode(lin, backend="sh:2:2560")
    b, _ = plf.encode(disp, backend="sh:2:2560")
    assert a.encoding == b.encoding == "display"
    np.testing.assert_allclose(a.reconstruct(EYES[0]), b.reconstruct(EYES[0]), atol=1e-5)
    c, _ = plf.encode(disp, backend="sh:2:2560", color_space="linear")
    assert c.encoding == "linear"


# --- Errors: exceptions with the library's message, never a crash ----------------------------


def small_samples():
    sim = plf.simulate()
    return {k: (np.array(v) if isinstance(v, np.ndarray) else v) for k, v in sim.items()}


def test_a_nan_colour_raises_value_error_naming_the_point_and_the_sample():
    s = small_samples()
    point = 123
    first = int(s["offsets"][point])
    s["colours"][first + 2, 1] = np.nan
    with pytest.raises(ValueError, match=rf"point {point}\b.*sample 2\b") as e:
        plf.encode(s, backend="sh:2:2560")
    assert "NaN" in str(e.value) or "finite" in str(e.value)


def test_a_zero_direction_or_normal_raises_value_error_naming_the_point():
    s = small_samples()
    s["directions"][int(s["offsets"][7])] = 0.0
    with pytest.raises(ValueError, match=r"point 7\b"):
        plf.encode(s, backend="sh:2:2560")
    s = small_samples()
    s["normals"][9] = 0.0
    with pytest.raises(ValueError, match=r"\b9\b"):
        plf.encode(s, backend="sh:2:2560")


@pytest.mark.parametrize(
    "change,error,pattern",
    [
        (lambda s: s.update(positions=s["positions"][:, :2]), ValueError, r"positions: expected shape \(N, 3\)"),
        (lambda s: s.update(normals=s["normals"][:-1]), ValueError, "normals: 4901 rows for 4902 positions"),
        (lambda s: s.update(colours=s["colours"][:-1]), ValueError, "colours"),
        (lambda s: s.update(offsets=s["offsets"][:-1]), ValueError, r"offsets: expected shape \(4903,\)"),
        (lambda s: s["offsets"].__setitem__(-1, 5), ValueError, "offsets: must run from 0"),
        (lambda s: s.update(offsets=s["offsets"].astype(np.float64)), TypeError, "offsets: expected an integer array"),
        (lambda s: s.update(colours=np.array([["a", "b", "c"]] * len(s["colours"]))), TypeError, "colours"),
    ],
)
def test_malformed_arrays_are_refused_naming_the_argument(change, error, pattern):
    s = small_samples()
    change(s)
    with pytest.raises(error, match=pattern):
        plf.encode(s, backend="sh:2:2560")


def test_decreasing_offsets_are_refused_by_the_library_naming_the_point():
    s = small_samples()
    s["offsets"][10], s["offsets"][11] = s["offsets"][11], s["offsets"][10]
    with pytest.raises(ValueError, match="offsets decrease at point"):
        plf.encode(s, backend="sh:2:2560")


def test_an_unknown_backend_or_option_is_refused_by_name():
    s = small_samples()
    with pytest.raises(ValueError, match="nerf:3"):
        plf.encode(s, backend="nerf:3")
    with pytest.raises(ValueError, match="lobes_per_point"):
        plf.encode(s, backend="sg:2", lobes_per_point=3)
    with pytest.raises(ValueError, match="q3"):
        plf.encode(s, backend="sh:2:2560", quantize="q3")
    with pytest.raises(TypeError, match="both"):
        plf.encode(s, s["normals"], backend="sh:2:2560")
    with pytest.raises(ValueError, match="color_space"):
        plf.encode(s, backend="sh:2:2560", color_space="hsv")


def test_truncated_and_damaged_files_raise_format_error_never_crash(cli_fields, tmp_path):
    good = cli_fields["sh_q8_compact_zstd"].read_bytes()
    cut = tmp_path / "cut.plf"
    for n in sorted({0, 1, 8, 15, 16, 40, len(good) // 3, len(good) // 2, len(good) - 5, len(good) - 1}):
        cut.write_bytes(good[:n])
        with pytest.raises(plf.FormatError) as e:
            plf.read(cut)
        assert isinstance(e.value, OSError)
        assert "cut.plf" in str(e.value)
    flipped = bytearray(good)
    for at in (20, len(good) // 2, len(good) - 10):
        flipped[at] ^= 0x10
        cut.write_bytes(bytes(flipped))
        with pytest.raises(plf.FormatError, match="cut.plf"):
            plf.read(cut)
        flipped[at] ^= 0x10
    with pytest.raises(FileNotFoundError, match="missing.plf"):
        plf.read(tmp_path / "missing.plf")
    with pytest.raises(OSError):
        plf.read(tmp_path)
    with pytest.raises(plf.FormatError, match="wrong magic|not a"):
        plf.read(SPHERE)


def test_bad_eyes_and_buffers_raise_value_error(cli_fields):
    field = plf.read(cli_fields["sh"])
    for eye in [(np.nan, 0.0, 1.0), (1.0, 2.0), (np.inf, 1.0, 1.0)]:
        with pytest.raises(ValueError, match="eye"):
            field.reconstruct(eye)
    with pytest.raises(ValueError, match="out"):
        field.reconstruct(EYES[0], out=np.zeros((3, 3), dtype=np.float32))
    with pytest.raises((ValueError, TypeError)):
        field.reconstruct(EYES[0], out=np.zeros((len(field), 3), dtype=np.float64))
    with pytest.raises(ValueError, match="threads"):
        field.reconstruct(EYES[0], threads=0)
    with pytest.raises(ValueError, match="4902"):
        field.reconstruct_indices(np.array([4902], dtype=np.uint32), EYES[0])


def test_bad_scene_and_dataset_paths_raise_with_the_file_named(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry]\nkind = 'torus'\n")
    with pytest.raises(ValueError, match="bad.toml"):
        plf.simulate(bad)
    with pytest.raises(OSError, match="nowhere"):
        plf.simulate(tmp_path / "nowhere.toml")
    with pytest.raises(OSError, match="transforms_train.json"):
        plf.capture(tmp_path)


# --- What a Python user reads --------------------------------------------------------------


def test_every_public_function_and_method_has_a_docstring():
    for f in (plf.read, plf.encode, plf.capture, plf.simulate, plf.psnr, plf.backends_help):
        assert f.__doc__ and len(f.__doc__) > 60, f
    for m in ("reconstruct", "reconstruct_many", "reconstruct_indices", "write", "describe", "tiled", "export_3dgs"):
        assert getattr(plf.Field, m).__doc__, m
    assert "sh:L:N" in plf.backends_help() and "quantize" in plf.backends_help()
    stubs = Path(plf.__file__).with_name("_plf.pyi")
    assert stubs.is_file() and Path(plf.__file__).with_name("py.typed").is_file()


def test_psnr_of_a_field_against_its_own_held_out_truth_is_finite_and_sensible(dataset):
    train = plf.capture(dataset)
    test = plf.capture(dataset, "test", truth=True)
    field, _ = plf.encode(train, backend="sh:3:2560")
    mean, _ = plf.encode(train, backend="sh:0:2560")
    scores = []
    for f in (field, mean):
        v = test["views"]
        pred = np.empty_like(test["colours"])
        point = np.repeat(np.arange(len(f)), np.diff(test["offsets"]).astype(np.int64))
        for view in np.unique(v):
            rows = np.flatnonzero(v == view)
            pred[rows] = f.reconstruct(test["eyes"][view])[point[rows]]
        scores.append(plf.psnr(pred, test["colours"]))
    assert 20.0 < scores[1] < scores[0] < 80.0
    assert plf.psnr(test["colours"], test["colours"]) == float("inf")
