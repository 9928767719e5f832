"""Shared fixtures: the repository, the plf-eval binary and fields it wrote."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
SPHERE = REPO / "scenes" / "sphere.toml"


def plf_eval_binary() -> Path:
    """The plf-eval the tests compare against: $PLF_EVAL, else the workspace's release build."""
    given = os.environ.get("PLF_EVAL")
    path = Path(given) if given else REPO / "target" / "release" / "plf-eval"
    if not path.is_file():
        raise RuntimeError(
            f"plf-eval not found at {path}: build it (cargo build --release -p plf-eval) or set PLF_EVAL"
        )
    return path


def run_cli(*args: object, cwd: Path = REPO) -> subprocess.CompletedProcess:
    """Run plf-eval with `args`; a failure shows its stderr."""
    cmd = [str(plf_eval_binary()), *map(str, args)]
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if p.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} exited {p.returncode}:\n{p.stderr}")
    return p


@pytest.fixture(scope="session")
def cli():
    return run_cli


@pytest.fixture(scope="session")
def dataset(tmp_path_factory) -> Path:
    """The sphere scene simulated into a capture dataset by the CLI, with the relative path the
    CLI and Python are both given (the path is recorded in the files)."""
    root = tmp_path_factory.mktemp("data")
    run_cli("simulate", SPHERE, "-o", root / "sphere", "--quiet")
    return root / "sphere"


@pytest.fixture(scope="session")
def cli_fields(tmp_path_factory) -> dict:
    """`.plf` files the CLI wrote from the sphere scene, one per backend form."""
    out = tmp_path_factory.mktemp("fields")
    forms = {
        "sh": ["--backend", "sh:3:2560"],
        "sh_q8_compact_zstd": ["--backend", "sh:4:2560", "-O", "quantize=q8", "--points", "compact", "--compress", "zstd"],
        "svd": ["--backend", "svd:40x40:20%"],
        "svd_yiq_bilinear": ["--backend", "svd:30x30:20%", "--color", "yiq", "-O", "lookup=bilinear"],
        "sg": ["--backend", "sg:2"],
        "sg_q8": ["--backend", "sg:2", "-O", "quantize=q8"],
    }
    files = {}
    for name, args in forms.items():
        path = out / f"{name}.plf"
        run_cli("encode", SPHERE, *args, "-o", path, "--quiet")
        files[name] = path
    return files


@pytest.fixture()
def workdir(tmp_path) -> Path:
    return tmp_path


def copy(src: Path, dst: Path) -> Path:
    shutil.copyfile(src, dst)
    return dst
