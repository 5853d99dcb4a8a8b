"""piaf from Python: render Monte Carlo images once, denoise them many times.

A render leaves a *capture* (formats/capture.md): per pixel and path-vertex layer a few
luminance clusters of the samples, plus G-buffers. ``piaf.open`` maps it and shows its
sections as read-only numpy arrays without copying; ``Capture.filter`` and
``Capture.reject`` rerun noise removal and the Poisson filter with other parameters
without tracing again. Everything is the ``piaf`` Rust library underneath, with the
command line's parameters, defaults, checks and error messages.

>>> import piaf
>>> cap = piaf.render("cornell", "out/cornell.capture", spp=16, width=64, height=64)
>>> image = cap.filter(density=8)          # (64, 64, 3) float32
>>> piaf.metrics(image, cap.radiance)["metrics"]["rel_mse"]
"""

from ._piaf import (
    CLUSTER_DTYPE,
    FILTER_DEFAULTS,
    METHODS,
    MIXINGS,
    OIDN_AVAILABLE,
    REJECTION_DEFAULTS,
    Capture,
    Error,
    InputError,
    Interrupted,
    OutputError,
    ParameterError,
    ResourceError,
    UnavailableError,
    __version__,
    archive,
    merge,
    metrics,
    open,
    read_exr,
    render,
    unarchive,
    write_exr,
)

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
    "__version__",
    "archive",
    "merge",
    "metrics",
    "open",
    "read_exr",
    "render",
    "unarchive",
    "write_exr",
]
