"""Taichi initialisation, done once per process and redone only when the arch or precision changes."""
import contextlib
import os
import sys

import numpy as np

import taichi as ti

ARCHS = {"cpu": ti.cpu, "gpu": ti.gpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "metal": ti.metal}
PRECISIONS = {"f32": ti.f32, "f64": ti.f64}

_current = None  # (arch, precision) of the live Taichi runtime


def ensure(arch: str = "cpu", precision: str = "f32") -> None:
    """Initialise Taichi for `arch` and `precision` unless it already is.

    Re-initialising invalidates every field made before, so a process that switches
    arch or precision must not use Simulations built under the old runtime.
    """
    global _current
    if arch not in ARCHS:
        raise ValueError(f"unknown arch {arch!r}; choose from {', '.join(ARCHS)}")
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose f32 or f64")
    key = (arch, precision)
    if _current == key:
        return
    if _current is not None:
        ti.reset()
    with contextlib.redirect_stdout(sys.stderr):  # ti.init prints the arch on stdout
        ti.init(
            arch=ARCHS[arch],
            default_fp=PRECISIONS[precision],
            offline_cache=True,
            debug=os.environ.get("TAICHI_SNOW_DEBUG") == "1",
            log_level=ti.WARN,
        )
    _current = key


def current_arch_name() -> str:
    """The backend Taichi actually runs on (it falls back to the CPU when a GPU is missing)."""
    return str(ti.lang.impl.current_cfg().arch).split(".")[-1]


def fill(field, array) -> None:
    """Copy a NumPy array into a field, cast to the field's own dtype (no precision warnings)."""
    field.from_numpy(np.ascontiguousarray(array, dtype=ti.lang.util.to_numpy_type(field.dtype)))
