"""Type stubs of the native module ``plf._plf`` (the public names are re-exported by ``plf``)."""

from typing import Optional, Sequence

import numpy as np
import numpy.typing as npt

__version__: str

class FormatError(OSError):
    """A file that is not valid in its format: truncated, damaged, of another version or backend."""

class Field:
    """A point light field: points (positions, unit normals) and one backend's representation."""

    def __len__(self) -> int: ...
    @property
    def kind(self) -> str:
        """The backend kind: ``"svd"``, ``"sh"`` or ``"sg"``."""
    @property
    def source(self) -> str:
        """Where the field came from (a scene, a dataset, arrays)."""
    @property
    def encoding(self) -> str:
        """What the colour values mean: ``"display"`` or ``"linear"``."""
    @property
    def positions(self) -> npt.NDArray[np.float32]:
        """Positions, a fresh ``(N, 3)`` float32 array."""
    @property
    def normals(self) -> npt.NDArray[np.float32]:
        """Unit normals, a fresh ``(N, 3)`` float32 array."""
    @property
    def nbytes(self) -> int:
        """Bytes of the ``.plf`` file ``write(path)`` writes (f32 points, no compression)."""
    @property
    def payload_nbytes(self) -> int:
        """Bytes of the representation's payload alone."""
    def describe(self) -> str:
        """The representation's parameters in words."""
    def channels(self) -> list[dict[str, object]]:
        """Per colour channel, what the backend reports of it: ``channel``, then figures."""
    def write(
        self, path: str, points: str = "f32", compress: str = "none", order: str = "input"
    ) -> None:
        """Write the field to a ``.plf`` file atomically; ``points`` ``"f32"`` or ``"compact"``,
        ``compress`` ``"none"`` or ``"zstd"``, ``order`` ``"input"`` or ``"morton"`` (points
        sorted along the Morton curve; colours unchanged, indices permuted)."""
    def reconstruct(
        self,
        eye: Sequence[float],
        out: Optional[npt.NDArray[np.float32]] = None,
        threads: Optional[int] = None,
    ) -> Optional[npt.NDArray[np.float32]]:
        """The colour of every point seen from ``eye``: ``(N, 3)`` float32 (or written to ``out``)."""
    def reconstruct_many(
        self, eyes: npt.NDArray[np.float32], threads: Optional[int] = None
    ) -> npt.NDArray[np.float32]:
        """``reconstruct`` for each row of ``eyes`` ``(E, 3)``: ``(E, N, 3)`` float32."""
    def reconstruct_indices(
        self, indices: npt.NDArray[np.uint32], eye: Sequence[float]
    ) -> npt.NDArray[np.float32]:
        """The colours of the points ``indices`` from ``eye``."""
    def export_3dgs(self, path: str) -> dict[str, object]:
        """Export as a Gaussian-splatting PLY (display values): exact for SH of order <= 3,
        refitted otherwise; returns ``gaussians``, ``method`` and, for a refit, ``reason``, ``rms``."""
    def tiled(self, n: int) -> "Field":
        """A field of ``n`` points repeating this one (for timing at scale)."""

def read(path: str) -> Field: ...
def encode(
    positions: npt.NDArray[np.float32],
    normals: npt.NDArray[np.float32],
    offsets: npt.NDArray[np.uint64],
    directions: npt.NDArray[np.float32],
    colours: npt.NDArray[np.float32],
    backend: str,
    options: list[tuple[str, str]],
    color_space: str,
    encoding: str,
    source: str,
    quiet: bool,
) -> tuple[Field, dict[str, object]]: ...
def capture(
    dataset_dir: str,
    split: str,
    truth: bool,
    no_manifest: bool,
    allow_outside: bool,
    encoding: str,
    orient_normals: bool,
) -> dict[str, object]: ...
def simulate(scene: Optional[str], encoding: str, quiet: bool) -> dict[str, object]: ...
def backends_help() -> str: ...
def encode_shard(
    input: Optional[str],
    backend: str,
    options: list[tuple[str, str]],
    index: int,
    shards: int,
    output: str,
    color_space: str,
    chunk_points: int,
    no_manifest: bool,
    allow_outside: bool,
    orient_normals: bool,
) -> dict[str, object]: ...
def merge(
    parts: list[str], output: str, points: str = "f32", compress: str = "none", order: str = "input"
) -> dict[str, object]: ...
