"""Type stubs of piaf._piaf, the native module (crates/python/src). Defaults written
``...`` are the piaf library's (see FILTER_DEFAULTS and REJECTION_DEFAULTS); they are
not repeated here so that there is one definition of them."""

import os
import pathlib
from typing import Any, Callable, Final, Optional, Sequence, Union, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "CLUSTER_DTYPE",
    "FILTER_DEFAULTS",
    "METHODS",
    "MIXINGS",
    "OIDN_AVAILABLE",
    "REJECTION_DEFAULTS",
    "Capture",
    "Error",
    "InputError",
    "Interrupted",
    "OutputError",
    "ParameterError",
    "ResourceError",
    "UnavailableError",
    "merge",
    "metrics",
    "open",
    "read_exr",
    "render",
    "write_exr",
    "__version__",
]

__version__: Final[str]

CLUSTER_DTYPE: Final[np.dtype[np.void]]
"""ClusterStatistics of formats/capture.md: radiance (3,) f4 at 0, irradiance (3,) f4 at
12, min f4 at 24, max f4 at 28, count_and_flag u4 at 32 (count in bits 0..31, outlier
flag in bit 31); 36 bytes."""

OIDN_AVAILABLE: Final[bool]
"""Whether this build has Intel Open Image Denoise (method="oidn")."""

METHODS: Final[list[str]]
"""The names of Capture.filter's methods."""

MIXINGS: Final[list[str]]
"""The names of the Poisson filter's mixings."""

FILTER_DEFAULTS: Final[dict[str, Any]]
"""Capture.filter's defaults, from piaf::FilterRequest::default() (density None: the
capture's samples per pixel clamped to 4..16, and with the binned mixing in the layers
of longer paths also to 4..32 and 4..64, a cluster kept by the share of the three it
passes; or no noise removal in front of OIDN)."""

REJECTION_DEFAULTS: Final[dict[str, Any]]
"""Capture.reject's defaults, from piaf::RejectionParams::paper() (density None: the
capture's samples per pixel clamped to 4..16, piaf::default_density, and in the layers
of longer paths also to 4..32 and 4..64: a cluster that fails any is flagged)."""

class Error(Exception):
    """Every error of piaf; its message is what the command line prints."""

class ParameterError(Error, ValueError):
    """A parameter out of its range, or options that do not go together."""

class InputError(Error, OSError):
    """An input that cannot be used: missing, damaged, of another version, or not
    compatible with the other inputs."""

class OutputError(Error, OSError):
    """An output that cannot be written."""

class UnavailableError(Error, RuntimeError):
    """Something this build does not have (e.g. the `oidn` feature)."""

class ResourceError(Error, MemoryError):
    """More than this machine has (the memory a render needs)."""

class Interrupted(Error, RuntimeError):
    """The work was stopped before anything could be written."""

_Path = Union[str, os.PathLike[str]]
_Image = Union[_Path, npt.ArrayLike]

@final
Band = tuple[
    int, npt.NDArray[np.float32], Optional[list[npt.NDArray[np.float32]]], str
]
"""A band of a filtered image: (first_row, pixels, rejected energy per layer or None,
source)."""

class Capture:
    """A capture opened read-only (memory-mapped, or read into memory). Section arrays
    are read-only views of the file without copying; they keep the capture alive."""

    @property
    def path(self) -> pathlib.Path: ...
    @property
    def in_memory(self) -> bool: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def n_layers(self) -> int: ...
    @property
    def max_clusters(self) -> int: ...
    @property
    def samples_per_pixel(self) -> int: ...
    @property
    def batch_size(self) -> int: ...
    @property
    def mu(self) -> float: ...
    @property
    def phi(self) -> float: ...
    @property
    def seed(self) -> int: ...
    @property
    def max_depth(self) -> int: ...
    @property
    def russian_roulette_depth(self) -> int: ...
    @property
    def piaf_version(self) -> str: ...
    @property
    def layers(self) -> list[dict[str, Any]]:
        """[{name, first_vertex, last_vertex}] (last_vertex None: no upper bound)."""
    @property
    def scene(self) -> dict[str, str]:
        """{name, content_hash}."""
    @property
    def camera(self) -> dict[str, Any]:
        """{eye, target, up, fov_y_deg}."""
    @property
    def timings(self) -> list[dict[str, Any]]:
        """[{stage, seconds}]."""
    @property
    def metadata(self) -> dict[str, str]: ...
    @property
    def header(self) -> dict[str, Any]:
        """The whole header, as `piaf inspect --json` has it."""
    @property
    def format_version(self) -> tuple[int, int]: ...
    @property
    def file_len(self) -> int: ...
    @property
    def address(self) -> int:
        """Address of the file's first byte in this process: a section array's data lies
        at address + that section's offset."""
    @property
    def sections(self) -> list[dict[str, Any]]:
        """The section table: tag, element_type, element_size, element_count, offset,
        length, crc32, known."""
    @property
    def cluster_index(self) -> npt.NDArray[np.uint32]:
        """(n_layers·height·width + 1,): pixel layer i's clusters are
        clusters[cluster_index[i]:cluster_index[i+1]], layer-major."""
    @property
    def clusters(self) -> npt.NDArray[np.void]:
        """(n_clusters,) of CLUSTER_DTYPE."""
    @property
    def outliers(self) -> npt.NDArray[np.bool_]:
        """(n_clusters,) outlier flags as in the file (a copy)."""
    @property
    def depth(self) -> npt.NDArray[np.float32]:
        """(height, width)."""
    @property
    def normal(self) -> npt.NDArray[np.float32]:
        """(height, width, 3)."""
    @property
    def texture(self) -> npt.NDArray[np.float32]:
        """(n_layers, height, width, 3)."""
    @property
    def emission(self) -> npt.NDArray[np.float32]:
        """(height, width, 3)."""
    @property
    def radiance(self) -> npt.NDArray[np.float32]:
        """(height, width, 3): the path-traced image."""
    @property
    def sample_count(self) -> npt.NDArray[np.uint32]:
        """(height, width)."""
    @property
    def sums(self) -> Optional[npt.NDArray[np.float64]]:
        """(height, width, 13 + 4·n_layers), or None without a SUMS section."""
    def verify(self) -> None:
        """Checks every checksum and invariant; raises InputError."""
    def statistics(self) -> dict[str, Any]:
        """The paper's Table 2 and more (`piaf inspect --json`'s "statistics")."""
    def inspect(self, verify: bool = False) -> dict[str, Any]:
        """What `piaf inspect --json` prints."""
    def filter(
        self,
        method: str = ...,
        density: Optional[int] = ...,
        sigma: int = ...,
        mu: float = ...,
        mixing: str = ...,
        mixture_prior: Optional[float] = None,
        patch_radius: int = ...,
        rejection: bool = ...,
        energy_keep: bool = ...,
    ) -> npt.NDArray[np.float32]:
        """Noise removal, then the filter: a new (height, width, 3) image, what
        `piaf filter` writes with the same options. Releases the GIL."""
    def filter_band(
        self,
        first_row: int,
        end_row: int,
        method: str = ...,
        density: Optional[int] = ...,
        sigma: int = ...,
        mu: float = ...,
        mixing: str = ...,
        mixture_prior: Optional[float] = None,
        patch_radius: int = ...,
        rejection: bool = ...,
        energy_keep: bool = ...,
        bin_scales: Optional[Sequence[float]] = None,
    ) -> Band:
        """Rows first_row..end_row of `filter`'s image, read from only those rows and
        their halo, as `piaf filter --rows` makes them: (first_row, image before the
        energy step, rejected energy per layer or None, source). `bin_scales`:
        `bin_scales()`, worked out once for every band, else each band reads every
        cluster for them (the binned mixing). Releases the GIL."""
    def bin_scales(self) -> list[float]:
        """Where the binned mixing places its bins: per layer, log2 of the luminance of
        its bottom lit bin's centre, from every cluster (a pass over them all)."""
    def stitch(self, bands: Sequence[Band]) -> npt.NDArray[np.float32]:
        """The image bands of `filter_band` make together (every row once, any order):
        `filter`'s image, bit for bit."""
    def reject(
        self, density: Optional[int] = ..., sigma: int = ..., mu: float = ...
    ) -> npt.NDArray[np.bool_]:
        """Noise removal alone: the (n_clusters,) outlier flags it sets. Releases the
        GIL."""

def open(path: _Path, in_memory: bool = False) -> Capture:
    """Opens a capture read-only (mapped; in_memory=True reads it whole)."""

def render(
    scene: str,
    out: _Path,
    *,
    spp: Optional[int] = None,
    seed: Optional[int] = None,
    width: Optional[int] = None,
    height: Optional[int] = None,
    max_depth: Optional[int] = None,
    camera: Optional[_Path] = None,
    progress: Optional[Callable[[int, int], object]] = None,
    in_memory: bool = False,
) -> Capture:
    """Renders scene into the capture out (+ .exr and .png beside it); None takes the
    library's default. Releases the GIL."""

def merge(captures: Sequence[_Path], out: _Path, in_memory: bool = False) -> Capture:
    """Merges renders of one scene with different seeds into out."""

def archive(
    capture: _Path,
    out: _Path,
    *,
    precision: str = ...,
    keep_sums: bool = ...,
    level: int = ...,
    in_memory: bool = False,
) -> dict[str, Any]:
    """Archives capture into out, checked by decoding ("exact" or "f16"); returns what
    `piaf inspect --json` shows as "archive". `open` opens archives too."""

def unarchive(archive: _Path, out: _Path, in_memory: bool = False) -> Capture:
    """Decodes an archive into the capture out and returns it opened."""

def metrics(test: _Image, reference: _Image) -> dict[str, Any]:
    """relMSE, SMAPE, PSNR, SSIM, HDR-FLIP: the dict `piaf metrics --json` prints."""

def read_exr(path: _Path) -> npt.NDArray[np.float32]:
    """An EXR as a (height, width, 3) float32 array."""

def write_exr(path: _Path, image: npt.ArrayLike) -> None:
    """Writes a (height, width, 3) array as a float EXR, atomically."""
