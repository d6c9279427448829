"""LightGBM trees scored through LightGBM's C API (``c_api.h``), without its Python package.

Scoring only. The package imports scipy.sparse and narwhals when it loads, about 0.3 s of a
`cellseq sequence` that must answer in 1 s (issue 29), and a ranker's decoding needs none of
it: only the library's model parser and predictor, which this calls in LightGBM's own shared
library (the one the package ships). Training keeps the package (`ranker.fit_ranker`), whose
model text is what this reads, so the scores are LightGBM's own.
"""

from __future__ import annotations

import ctypes
import importlib.util
import sys
import weakref
from functools import cache
from pathlib import Path

import numpy as np

_DTYPE_FLOAT64 = 1  # C_API_DTYPE_FLOAT64
_PREDICT_NORMAL = 0  # C_API_PREDICT_NORMAL: the raw score of each row
_ALL_ITERATIONS = -1


@cache
def _library() -> ctypes.CDLL:
    """LightGBM's shared library, from where its package keeps it (not importing it)."""
    spec = importlib.util.find_spec("lightgbm")
    if spec is None or spec.origin is None:
        raise ImportError("LightGBM is not installed (pip install lightgbm)")
    name = {"darwin": "lib_lightgbm.dylib", "win32": "lib_lightgbm.dll"}.get(
        sys.platform, "lib_lightgbm.so"
    )
    lib = ctypes.cdll.LoadLibrary(str(Path(spec.origin).parent / "lib" / name))
    lib.LGBM_GetLastError.restype = ctypes.c_char_p
    return lib


def _call(status: int) -> None:
    """Raise LightGBM's own message where a C API call failed."""
    if status != 0:
        raise ValueError(_library().LGBM_GetLastError().decode(errors="replace"))


class Trees:
    """A LightGBM model, parsed from its model text, that scores rows of features."""

    def __init__(self, text: str) -> None:
        """ValueError (LightGBM's message) when ``text`` is not a LightGBM model."""
        lib = _library()
        handle = ctypes.c_void_p()
        iterations = ctypes.c_int()
        _call(
            lib.LGBM_BoosterLoadModelFromString(
                text.encode(), ctypes.byref(iterations), ctypes.byref(handle)
            )
        )
        self._handle = handle
        weakref.finalize(self, lib.LGBM_BoosterFree, handle)
        classes = ctypes.c_int()
        _call(lib.LGBM_BoosterGetNumClasses(handle, ctypes.byref(classes)))
        if classes.value != 1:  # one score a row is all a ranker reads
            raise ValueError(f"expected one score per row, the model has {classes.value} classes")

    def num_feature(self) -> int:
        """The number of columns the trees were fitted on."""
        out = ctypes.c_int()
        _call(_library().LGBM_BoosterGetNumFeature(self._handle, ctypes.byref(out)))
        return out.value

    def predict(self, rows: np.ndarray, num_threads: int = 1) -> np.ndarray:
        """The trees' raw score of each row of ``rows`` (rows × num_feature); one thread by
        default, as a decoding step's few dozen rows cost less than LightGBM's pool."""
        x = np.ascontiguousarray(rows, dtype=np.float64)
        if x.ndim != 2:
            raise ValueError(f"expected rows × columns, got shape {x.shape}")
        out = np.empty(len(x))
        if not len(x):
            return out
        written = ctypes.c_int64()
        _call(
            _library().LGBM_BoosterPredictForMat(
                self._handle,
                x.ctypes.data_as(ctypes.c_void_p),
                _DTYPE_FLOAT64,
                ctypes.c_int32(x.shape[0]),
                ctypes.c_int32(x.shape[1]),
                1,  # row-major
                _PREDICT_NORMAL,
                0,  # from the first iteration
                _ALL_ITERATIONS,
                f"num_threads={int(num_threads)}".encode(),
                ctypes.byref(written),
                out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
            )
        )
        if written.value != len(x):
            raise ValueError(f"LightGBM wrote {written.value} scores for {len(x)} rows")
        return out
