"""Point light fields from numpy: per-point, view-dependent colour.

A point light field stores, for every point of a cloud (positions and unit normals), a compact
function of the view direction: truncated SVD of a tangent-plane grid (``svd``), real spherical
harmonics of any order (``sh``) or spherical Gaussian lobes (``sg``). This package is the Rust
library's own code behind a numpy interface: the files it reads and writes are the ``.plf``
files of ``plf-eval``, and its colours are bit-identical to the library's batch kernels.

    >>> import plf
    >>> samples = plf.simulate()                         # the embedded sphere scene
    >>> field, report = plf.encode(samples, backend="sh:4:2560")
    >>> rgb = field.reconstruct([4.0, 1.0, 2.0])         # (N, 3) float32, display values
    >>> field.write("sphere.plf")

Arrays are float32, shape ``(N, 3)``, C-contiguous; other dtypes and layouts are converted
(a copy), wrong shapes are refused with a ``ValueError`` naming the argument. Errors carry the
library's message: a file the system refuses raises the matching ``OSError`` subclass
(``FileNotFoundError``, ...), a file that is not valid (truncated, damaged, of another version)
raises :class:`FormatError` (an ``OSError``), invalid data raise ``ValueError`` naming the point
and the sample.
"""

from __future__ import annotations

from os import PathLike
from typing import Any, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _plf
from ._plf import Field, FormatError

__all__ = [
    "Field",
    "FormatError",
    "read",
    "encode",
    "capture",
    "simulate",
    "psnr",
    "backends_help",
    "__version__",
]

__version__: str = _plf.__version__

PathType = Union[str, "PathLike[str]"]

_SAMPLE_KEYS = ("positions", "normals", "offsets", "directions", "colours")


def read(path: PathType) -> Field:
    """Read a ``.plf`` file (any version this build reads, any backend it links).

    Raises ``FileNotFoundError`` (or another ``OSError``) when the file cannot be opened, and
    :class:`FormatError` when it is truncated, damaged (its checksum), of a newer version or of
    a backend this build does not link; the message names the file and what is wrong.
    """
    return _plf.read(_path(path, "path"))


def _path(p: Any, name: str) -> str:
    try:
        import os

        return os.fspath(p)
    except TypeError:
        raise TypeError(f"{name}: expected a path (str or os.PathLike), got {type(p).__name__}") from None


def _rows3(a: Any, name: str) -> np.ndarray:
    """``a`` as a C-contiguous float32 (N, 3) array (a copy when it is not one already)."""
    try:
        arr = np.asarray(a)
    except Exception as e:  # noqa: BLE001 - any failure to make an array is the caller's argument
        raise TypeError(f"{name}: expected an array of shape (N, 3), got {type(a).__name__}: {e}") from None
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{name}: expected a real numeric array of shape (N, 3), got dtype {arr.dtype}")
    if arr.ndim == 1 and arr.shape[0] == 0:
        arr = arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (N, 3), got {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float32)


def _eye(eye: Any) -> Tuple[float, float, float]:
    e = np.asarray(eye, dtype=np.float64).reshape(-1)
    if e.shape != (3,):
        raise ValueError(f"eye: expected three coordinates, got shape {np.shape(eye)}")
    if not np.all(np.isfinite(e)):
        raise ValueError(f"eye: expected finite coordinates, got {e.tolist()}")
    return (float(e[0]), float(e[1]), float(e[2]))


def _offsets(a: Any, points: int, samples: int) -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype.kind not in "iu":
        raise TypeError(f"offsets: expected an integer array, got dtype {arr.dtype}")
    if arr.ndim != 1 or arr.shape[0] != points + 1:
        raise ValueError(f"offsets: expected shape ({points + 1},) (points + 1), got {arr.shape}")
    if arr.shape[0] and arr.min() < 0:
        i = int(np.argmax(arr < 0))
        raise ValueError(f"offsets: negative value {int(arr[i])} at index {i}")
    if arr.shape[0] and (arr[0] != 0 or arr[-1] != samples):
        raise ValueError(
            f"offsets: must run from 0 to {samples} (the number of samples), got {int(arr[0])}..{int(arr[-1])}"
        )
    return np.ascontiguousarray(arr, dtype=np.uint64)


def encode(
    positions: Union[np.ndarray, Mapping[str, Any]],
    normals: Optional[np.ndarray] = None,
    offsets: Optional[np.ndarray] = None,
    directions: Optional[np.ndarray] = None,
    colours: Optional[np.ndarray] = None,
    backend: str = "sh:4:2560",
    plan: Optional[str] = None,
    color_space: str = "display",
    *,
    color: Optional[str] = None,
    encoding: Optional[str] = None,
    source: Optional[str] = None,
    quiet: bool = True,
    **options: Any,
) -> Tuple[Field, dict]:
    """Fit a point light field to colour samples with one backend.

    The samples are flat arrays (the library's ``SampleSet`` layout): ``positions`` and
    ``normals`` ``(N, 3)``; ``offsets`` ``(N + 1,)`` integers, where point ``i``'s samples are
    rows ``offsets[i]:offsets[i + 1]`` of ``directions`` ``(S, 3)`` (point to eye, world
    coordinates; any length, normalised here) and ``colours`` ``(S, 3)`` (RGB). Samples at
    or below a point's horizon are dropped and counted in the report. Instead of the five
    arrays, ``positions`` may be the dict :func:`capture` or :func:`simulate` returns; its
    ``source`` and ``encoding`` are then used too.

    ``backend`` is a specification as ``plf-eval encode --backend`` takes it:
    ``sh:L:N`` (order L, about N sphere directions), ``svd:MxN:T%`` or ``svd:MxN:k=K``,
    ``sg:K``, optionally followed by its options as a matrix row's ``spec`` writes them
    (``"sg:2 quantize=q8"``); :func:`backends_help` lists every form and option. ``options``
    are the backend's options as keywords, set on top of those (``quantize="q8"``,
    ``budget="auto:0.5"``, ``lookup="bilinear"``, ``fit="projection"``, ...); ``color``
    (``"rgb"`` or ``"yiq"``) and ``plan`` (``"Y:4,I:1,Q:1"``) choose the colour model and the
    budget per channel.

    ``encoding`` says what the input colours are (``"display"``, the default, or
    ``"linear"``); ``color_space`` which values the field is fitted and stored in (the
    default ``"display"``, as the paper's comparisons and photographs are). ``source`` is
    recorded in the file (``inspect`` shows it).

    Returns the field and a report dict (points, samples, dropped_below_horizon,
    points_without_samples, ..., seconds).

    Raises ``ValueError`` for inconsistent arrays, an unknown backend or option, a zero or
    non-finite direction or normal, or a NaN or infinite colour, naming the point and the
    sample; ``TypeError`` for an argument that is not a numeric array.
    """
    if isinstance(positions, Mapping):
        d = positions
        missing = [k for k in _SAMPLE_KEYS if k not in d]
        if missing:
            raise ValueError(f"samples dict: missing {', '.join(missing)}")
        given = [n for n, v in zip(_SAMPLE_KEYS[1:], (normals, offsets, directions, colours)) if v is not None]
        if given:
            raise TypeError(f"encode: pass either a samples dict or the arrays, not both ({', '.join(given)} given)")
        positions, normals, offsets, directions, colours = (d[k] for k in _SAMPLE_KEYS)
        encoding = encoding if encoding is not None else d.get("encoding")
        source = source if source is not None else d.get("source")
    else:
        absent = [n for n, v in zip(_SAMPLE_KEYS[1:], (normals, offsets, directions, colours)) if v is None]
        if absent:
            raise TypeError(f"encode: missing {', '.join(absent)} (or pass a samples dict)")
    p = _rows3(positions, "positions")
    n = _rows3(normals, "normals")
    if n.shape[0] != p.shape[0]:
        raise ValueError(f"normals: {n.shape[0]} rows for {p.shape[0]} positions")
    d_ = _rows3(directions, "directions")
    c = _rows3(colours, "colours")
    if c.shape[0] != d_.shape[0]:
        raise ValueError(f"colours: {c.shape[0]} rows for {d_.shape[0]} directions")
    o = _offsets(offsets, p.shape[0], d_.shape[0])
    if not isinstance(backend, str):
        raise TypeError(f"backend: expected a specification string such as 'sh:4:2560', got {type(backend).__name__}")
    opts = {k: _option(k, v) for k, v in options.items()}
    if color is not None:
        opts["color"] = _option("color", color)
    if plan is not None:
        opts["plan"] = _option("plan", plan)
    return _plf.encode(
        p,
        n,
        o,
        d_,
        c,
        backend,
        list(opts.items()),
        color_space,
        encoding if encoding is not None else "display",
        source if source is not None else "numpy arrays (plf.encode)",
        bool(quiet),
    )


def _option(key: str, value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (str, int, float)):
        return str(value)
    raise TypeError(f"option {key}: expected a string or a number, got {type(value).__name__}")


def capture(
    dataset_dir: PathType,
    split: str = "train",
    *,
    truth: bool = False,
    no_manifest: bool = False,
    allow_outside: bool = False,
    encoding: str = "display",
    orient_normals: bool = False,
) -> dict:
    """Capture colour samples from a dataset folder (the NeRF-synthetic layout: ``points.ply``,
    ``transforms_<split>.json``, images; ``plf-eval capture`` reads the same).

    For every point and camera of the split: the facing, frame, alpha and depth tests, then the
    colour at the point's projection (bilinear, alpha-weighted; ``truth=True``: the nearest
    pixel as the photograph has it, the convention for held-out scores). Returns a dict with the
    arrays :func:`encode` takes (``positions``, ``normals``, ``offsets``, ``directions``,
    ``colours`` in ``encoding``), ``views`` (the camera of each sample, ``uint32``), ``eyes``
    (each camera's centre, ``(V, 3)``), ``source``, ``encoding`` and ``report`` (what each test
    removed).

    ``no_manifest`` accepts a hand-made dataset without ``plf-manifest.json`` (real photographs);
    ``allow_outside`` a ``file_path`` leaving the folder; ``orient_normals`` turns each normal
    toward the training cameras that see its point (``plf-eval --orient-normals``; the report's
    ``orientation`` says how many turned), for normals estimated without a sign.

    Raises ``OSError`` subclasses for missing or unreadable files and :class:`FormatError` for
    invalid ones, naming the file.
    """
    return _plf.capture(
        _path(dataset_dir, "dataset_dir"),
        split,
        bool(truth),
        bool(no_manifest),
        bool(allow_outside),
        encoding,
        bool(orient_normals),
    )


def simulate(scene: Optional[PathType] = None, *, encoding: str = "display", quiet: bool = True) -> dict:
    """Simulate a scene file (TOML, ``scenes/README.md`` of the repository) and return its
    training samples as the dict :func:`encode` takes (``positions``, ``normals``, ``offsets``,
    ``directions``, ``colours`` in ``encoding``, ``source``, ``encoding``). Without a scene,
    the embedded reference sphere (``scenes/sphere.toml``) the matrix runs on.

    The simulator computes only the effects the scene lists. Raises ``ValueError`` naming the
    file, the field and its line for an invalid scene, and ``OSError`` for an unreadable one.
    """
    return _plf.simulate(None if scene is None else _path(scene, "scene"), encoding, bool(quiet))


def psnr(predicted: Any, truth: Any, peak: float = 1.0) -> float:
    """PSNR in dB of colours against the truth, both ``(..., 3)`` (values clamped to
    ``[0, peak]`` as an image would show them); infinite when they are equal."""
    a = np.clip(np.asarray(predicted, dtype=np.float64), 0.0, peak)
    b = np.clip(np.asarray(truth, dtype=np.float64), 0.0, peak)
    if a.shape != b.shape:
        raise ValueError(f"psnr: shapes differ: {a.shape} and {b.shape}")
    mse = float(np.mean((a - b) ** 2)) if a.size else 0.0
    return float("inf") if mse == 0.0 else float(10.0 * np.log10(peak * peak / mse))


def backends_help() -> str:
    """Every backend's specification forms and options, as ``plf-eval encode --help`` lists them."""
    return _plf.backends_help()

