"""The recall loop compiled to native code: ``native/recall_kernel.c`` (see :mod:`native`).

The numpy engine of :mod:`lstm_planner_core.recall` spends about two thirds of a single query's
recall in numpy's per-call overhead (a dozen small array operations per step). This engine
runs the same step loop, on the same prepared weights, in one C call per batch. It is an
accelerator only: the numpy engine stays the reference (tests compare the two), and
``RecallConfig(engine="auto")`` falls back to it where no C compiler is found.

Determinism: the kernel computes each query with the same float operations whatever the
batch (see the C file), so batched and single recall give identical paths, and the same query
gives the same path on every run. Its tanh is a rational approximation (absolute error 4e-7),
so its paths differ from the numpy engine's by float32 rounding (~1e-6 network units).
"""

from __future__ import annotations

import ctypes
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, cast

import numpy as np

from lstm_planner_core.native import F32P, NativeUnavailable, library

if TYPE_CHECKING:
    from lstm_planner_core.recall_engine import NumpyEngine, RecallConfig

_MAX_LAYERS = 8   # MAX_LAYERS in the C file
_CHUNK = 16       # CHUNK in the C file: gate widths are padded to a multiple of it
_ROWS = 16        # ROWS in the C file: queries per block
_ACTS = {"tanh": 0, "relu": 1, "sigmoid": 2, "linear": 3}
_OUTPUT_MODES = {"absolute": 0, "residual": 1, "cell": 2}   # OUT_* in the C file


class Net(ctypes.Structure):
    """The C kernel's ``Net``: sizes and pointers to the prepared weights."""

    _fields_ = [("hidden", ctypes.c_int32), ("path_hidden", ctypes.c_int32),
                ("layers", ctypes.c_int32), ("hypotheses", ctypes.c_int32),
                ("output_mode", ctypes.c_int32), ("act", ctypes.c_int32),
                ("gate_stride", ctypes.c_int32), ("head_width", ctypes.c_int32),
                ("path_prev_t", F32P), ("path_goal_t", F32P), ("path_b", F32P),
                ("fused_t", F32P * _MAX_LAYERS), ("bias", F32P * _MAX_LAYERS),
                ("head_t", F32P), ("head_b", F32P),
                ("patch_size", ctypes.c_int32), ("patch_hidden", ctypes.c_int32),
                ("patch_stride", ctypes.c_int32), ("patch_t", F32P), ("patch_b", F32P),
                ("patch_offset", ctypes.c_int32)]


class Queries(ctypes.Structure):
    """The C kernel's ``Queries``: one call's inputs (addresses into numpy arrays)."""

    _fields_ = [("gate_const", ctypes.c_void_p), ("gc_stride", ctypes.c_int64),
                ("starts", ctypes.c_void_p), ("goals", ctypes.c_void_p),
                ("images", ctypes.c_void_p), ("image_index", ctypes.c_void_p),
                ("image_size", ctypes.c_int32)]


def _f32_ptr(a: np.ndarray | None):
    return None if a is None else a.ctypes.data_as(F32P)


def _packed(w: np.ndarray) -> np.ndarray:
    """``[in, stride]`` -> ``[stride / CHUNK, in, CHUNK]``: each chunk's column strip
    contiguous, the layout of the kernel's matrix-vector products."""
    return np.ascontiguousarray(w.reshape(w.shape[0], -1, _CHUNK).transpose(1, 0, 2))


class NativeEngine:
    """The recall loop of a numpy :class:`~lstm_planner_core.recall_engine.NumpyEngine` in C.

    Takes the numpy engine's prepared float32 weights (one preparation for both engines) and
    offers the same :meth:`gate_const` and :meth:`run`.

    Raises:
        NativeUnavailable: the kernel cannot be built here, or the network is not one it
            runs (float64 weights, more than 8 layers).
    """

    def __init__(self, engine: "NumpyEngine") -> None:
        if engine.dtype != np.float32:
            raise NativeUnavailable("the native kernel runs float32 only")
        if len(engine.fused_t) > _MAX_LAYERS:
            raise NativeUnavailable(f"the native kernel runs at most {_MAX_LAYERS} layers")
        act = _ACTS.get(engine.act_name)
        if act is None:
            raise NativeUnavailable(f"unknown branch activation {engine.act_name!r}")
        self._lib = library()
        self._engine = engine
        h = engine.hidden
        self._stride = -(-4 * h // _CHUNK) * _CHUNK
        pad = self._stride - 4 * h

        def f32(a: np.ndarray, cols_pad: int = 0) -> np.ndarray:
            a = np.asarray(a, dtype=np.float32)
            if cols_pad:
                a = np.pad(a, [(0, 0)] * (a.ndim - 1) + [(0, cols_pad)])
            return np.ascontiguousarray(a)

        # Kept as attributes: the structure holds raw pointers into them.
        self._arrays = {
            "path_prev_t": f32(engine.path_prev_t), "path_goal_t": f32(engine.path_goal_t),
            "path_b": None if engine.path_b is None else f32(engine.path_b)}
        self._fused = [_packed(f32(w, pad)) for w in engine.fused_t]

        def layer(name: str, weight_t: np.ndarray, bias: np.ndarray | None) -> int:
            """A dense layer's packed weights ``[in, width]`` and bias (zeros where it has
            none), padded to whole chunks, into ``_arrays``; returns the padded width."""
            width = weight_t.shape[1]
            cols_pad = -width % _CHUNK
            self._arrays[f"{name}_t"] = _packed(f32(weight_t, cols_pad))
            self._arrays[f"{name}_b"] = f32(np.zeros(width) if bias is None else bias,
                                            cols_pad)
            return width + cols_pad

        head_width = engine.head_t.shape[1]
        layer("head", engine.head_t, engine.head_b)
        self._bias = [f32(b, pad) for b in engine.bias]
        patch_stride = (layer("patch", engine.patch_t, engine.patch_b) if engine.patch_size
                        else 0)
        net = Net(hidden=h, path_hidden=engine.path_hidden, layers=len(self._fused),
                  hypotheses=engine.hypotheses, output_mode=_OUTPUT_MODES[engine.output_mode],
                  act=act, gate_stride=self._stride, head_width=head_width,
                  patch_size=engine.patch_size, patch_hidden=engine.patch_hidden,
                  patch_stride=patch_stride, patch_offset=int(engine.patch_offset))
        for name in ("path_prev_t", "path_goal_t", "path_b", "head_t", "head_b", "patch_t",
                     "patch_b"):
            if name in self._arrays:
                setattr(net, name, _f32_ptr(self._arrays[name]))
        for i, (w, b) in enumerate(zip(self._fused, self._bias)):
            net.fused_t[i], net.bias[i] = _f32_ptr(w), _f32_ptr(b)
        self._net = net
        self._net_address = ctypes.addressof(net)
        self.dtype = np.float32

    def gate_const(self, codes: np.ndarray) -> np.ndarray:
        """``[M, 4H]`` constant first-layer gate input of codes ``[M, 108]``."""
        return self._engine.gate_const(codes)

    def run(self, gate_const: np.ndarray, starts: np.ndarray, goals: np.ndarray,
            config: "RecallConfig", images: np.ndarray | None = None,
            image_index: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`lstm_planner_core.recall_engine.NumpyEngine.run`."""
        b = starts.shape[0]
        # The images and their index are set whenever the model has a local view.
        image_size = cast(np.ndarray, images).shape[-1] if self._engine.patch_size else 0
        gc = np.asarray(gate_const, dtype=np.float32)
        if gc.shape[1] != self._stride:
            gc = np.pad(gc, [(0, 0), (0, self._stride - gc.shape[1])])
        gc = np.ascontiguousarray(gc)
        s = np.ascontiguousarray(starts, dtype=np.float32)
        g = np.ascontiguousarray(goals, dtype=np.float32)
        active = np.ascontiguousarray(~self._engine.at_goal(starts, goals, config),
                                      dtype=np.uint8)
        nodes = np.empty((b, config.max_steps, 2), dtype=np.float64)
        steps = np.empty(b, dtype=np.int64)
        reached = np.empty(b, dtype=np.uint8)
        per_row = gc.shape[0] > 1

        def part(lo: int, hi: int) -> int:
            # Row slices of C-contiguous arrays: the addresses of row lo.
            queries = Queries(
                gate_const=gc[lo if per_row else 0:].ctypes.data,
                gc_stride=self._stride if per_row else 0, starts=s[lo:].ctypes.data,
                goals=g[lo:].ctypes.data, image_size=image_size,
                images=cast(np.ndarray, images).ctypes.data if image_size else None,
                image_index=(cast(np.ndarray, image_index)[lo:].ctypes.data if image_size
                             else None))
            return self._lib.lp_recall(
                self._net_address, hi - lo, ctypes.addressof(queries), active[lo:].ctypes.data,
                config.max_steps, config.goal_threshold ** 2, nodes[lo:].ctypes.data,
                steps[lo:].ctypes.data, reached[lo:].ctypes.data)

        # ctypes releases the GIL during the call, so threads run the parts in parallel. A
        # query's path does not depend on the other queries of its call (see the C file).
        parts = min(config.threads, b // (2 * _ROWS)) if b else 1
        if parts <= 1:
            codes = [part(0, b)]
        else:
            bounds = [b * k // parts for k in range(parts + 1)]
            with ThreadPoolExecutor(parts) as pool:
                codes = list(pool.map(part, bounds[:-1], bounds[1:]))
        if any(codes):
            raise MemoryError(f"native recall failed (codes {codes})")
        return nodes, steps, reached.astype(bool)
