"""The recall engine's parts shared by the numpy reference and the C kernel: the settings
(:class:`RecallConfig`), the error, and :class:`NumpyEngine`, the path LSTM's weights prepared
once (transposed, gate-permuted, fused) with the recall steps in numpy.
:mod:`lstm_planner_core.native_recall` reads the prepared weights of a :class:`NumpyEngine`;
:mod:`lstm_planner_core.recall` runs either.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
import torch

from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.networks import PathLSTM
from lstm_planner_core.validate import require_finite, require_int

DTYPES: dict[str, type[np.floating]] = {"float32": np.float32, "float64": np.float64}
_ENGINES = ("auto", "numpy", "native")


class RecallError(LstmPlannerError, ValueError):
    """Raised for recall inputs of the wrong shape or a configuration that cannot work."""


@dataclass(frozen=True)
class RecallConfig:
    """How recall runs.

    Attributes:
        goal_threshold: stop when a recalled node is within this distance of the goal
            (network units; 0.05 = 0.05 m on the paper's maps).
        max_steps: give up after this many recalled nodes (the goal is joined anyway and the
            result says the goal was not reached).
        keep_final_node: keep the node that came within the threshold before the goal (True)
            or replace it by the goal (False).
        dtype: ``float32`` (default: the training precision, and half the memory traffic of
            float64, which dominates single-query latency) or ``float64``.
        engine: ``auto`` (default: the compiled kernel of :mod:`native_recall` where a C
            compiler is found and ``dtype`` is float32, else numpy), ``numpy`` (the reference)
            or ``native`` (the compiled kernel, or :class:`RecallError`).
        threads: CPU threads the native engine splits a large batch over (blocks of queries
            are independent: the paths are the same for any value). The numpy engine ignores
            it (its BLAS has its own threads).
    """

    goal_threshold: float = 0.05
    max_steps: int = 40
    keep_final_node: bool = True
    dtype: str = "float32"
    engine: str = "auto"
    threads: int = 1

    def __post_init__(self) -> None:
        require_finite(self.goal_threshold, "goal_threshold", RecallError, above=0.0)
        require_int(self.max_steps, "max_steps", RecallError)
        if self.dtype not in DTYPES:
            raise RecallError(f"dtype must be one of {sorted(DTYPES)}, got {self.dtype!r}")
        require_int(self.threads, "threads", RecallError)
        if self.engine not in _ENGINES:
            raise RecallError(f"engine must be one of {list(_ENGINES)}, got {self.engine!r}")


def _act(name: str):
    """numpy version of a branch activation name: ``f(x, out=None)``."""
    if name == "tanh":
        return np.tanh
    if name == "relu":
        return lambda x, out=None: np.maximum(x, 0.0, out=out)
    if name == "sigmoid":
        def sigmoid(x, out=None):
            y = np.tanh(0.5 * x, out=out)
            y *= 0.5
            y += 0.5
            return y
        return sigmoid
    def identity(x, out=None):
        if out is None:
            return x
        out[...] = x
        return out
    return identity


class NumpyEngine:
    """The path LSTM's recall steps in numpy (weights copied once, float64 or float32)."""

    def __init__(self, lstm: PathLSTM, dtype: type[np.floating]) -> None:
        cfg = lstm.config
        self.dtype = dtype
        self.output_mode = cfg.output_mode
        self.act_name = cfg.branch_activation
        self.act = _act(cfg.branch_activation)
        self.hidden = cfg.hidden_size
        self.code_hidden = cfg.code_hidden
        self.path_hidden = cfg.path_hidden

        def arr(t: torch.Tensor) -> np.ndarray:
            return t.detach().cpu().double().numpy().astype(dtype)

        sd = {k: arr(v) for k, v in lstm.state_dict().items()}
        zeros_h = np.zeros(4 * self.hidden, dtype=dtype)
        self.code_w = sd["code_branch.weight"]
        self.code_b = sd.get("code_branch.bias")
        w_path = sd["path_branch.weight"]                      # [Hp, 4]: prev (2), goal (2)
        self.path_prev_t = np.ascontiguousarray(w_path[:, :2].T)   # [2, Hp]
        self.path_goal_t = np.ascontiguousarray(w_path[:, 2:].T)   # [2, Hp]
        self.path_b = sd.get("path_branch.bias")
        # The sigmoid gates (i, f, o) are evaluated as 0.5 * tanh(0.5 * z) + 0.5: their weight
        # rows are pre-scaled by 0.5 (a power of two, so exactly), and one tanh per step covers
        # all four gates. The gate order of torch (i, f, g, o) is permuted to (i, f, o, g) so
        # that the three sigmoid gates are one contiguous block.
        h = self.hidden
        order = np.concatenate([np.arange(0, 2 * h), np.arange(3 * h, 4 * h),
                                np.arange(2 * h, 3 * h)])
        scale = np.concatenate([np.full(3 * h, 0.5), np.ones(h)]).astype(dtype)
        self.fused_t: list[np.ndarray] = []     # per layer [in + H, 4H]: [W_ih | W_hh]^T
        self.bias: list[np.ndarray] = []
        for layer in range(cfg.num_layers):
            w_ih, w_hh = sd[f"cells.{layer}.weight_ih"], sd[f"cells.{layer}.weight_hh"]
            b = zeros_h.copy()
            for name in (f"cells.{layer}.bias_ih", f"cells.{layer}.bias_hh"):
                if sd.get(name) is not None:
                    b = b + sd[name]
            w_ih, w_hh, b = w_ih[order], w_hh[order], b[order] * scale
            if layer == 0:
                self.code_gate_w = w_ih[:, :self.code_hidden] * scale[:, None]    # [4H, Hc]
                w_ih = w_ih[:, self.code_hidden:]
            fused = np.concatenate([w_ih, w_hh], axis=1) * scale[:, None]
            self.fused_t.append(np.ascontiguousarray(fused.T))
            self.bias.append(b)
        self.head_t = np.ascontiguousarray(sd["head.weight"].T)     # [H, 2K (+ K scores)]
        self.head_b = sd.get("head.bias")
        self.hypotheses = cfg.hypotheses
        self.patch_size = cfg.patch_size
        self.patch_hidden = cfg.patch_hidden if cfg.patch_size else 0
        self.patch_offset = cfg.patch_offset
        if cfg.patch_size:
            # [P * P (+ 2 cell offset inputs), Hq]
            self.patch_t = np.ascontiguousarray(sd["patch_branch.weight"].T)
            self.patch_b = sd.get("patch_branch.bias")
            half = cfg.patch_size // 2
            offsets = np.arange(-half, half + 1)
            # Row-major (y outer, x inner), as networks.local_patches.
            self.patch_rows = np.repeat(offsets, cfg.patch_size)
            self.patch_cols = np.tile(offsets, cfg.patch_size)

    def local_view(self, prev: np.ndarray, images: np.ndarray, image_index: np.ndarray,
                   out: np.ndarray) -> np.ndarray:
        """The local view's branch output ``out [B, Hq]`` at nodes ``prev [B, 2]``; returns
        the nodes' cells ``floor((prev + 1) * N / 2)`` (engine dtype ``[B, 2]``: x, y), which
        cell steps start from.

        ``images``: float32 ``[M, N, N]``; ``image_index``: int64 ``[B]``. The cells (and
        cell offsets) are those of :func:`~lstm_planner_core.networks.local_patches` (and
        :func:`~lstm_planner_core.networks.cell_offsets`), the same float operations in the
        engine's dtype.
        """
        n = images.shape[-1]
        scaled = (prev + self.dtype(1.0)) * self.dtype(n / 2.0)
        floored = np.floor(scaled)
        cell = floored.astype(np.int64)
        rows = cell[:, 1, None] + self.patch_rows
        cols = cell[:, 0, None] + self.patch_cols
        inside = (rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)
        flat = (image_index[:, None] * (n * n) + np.clip(rows, 0, n - 1) * n
                + np.clip(cols, 0, n - 1))
        patch = np.where(inside, images.reshape(-1)[flat], 1.0).astype(self.dtype)
        if self.patch_offset:
            offset = (scaled - floored - self.dtype(0.5)).astype(self.dtype)
            patch = np.concatenate([patch, offset], axis=1)
        np.matmul(patch, self.patch_t, out=out)
        if self.patch_b is not None:
            out += self.patch_b
        self.act(out, out=out)
        return floored

    def gate_const(self, codes: np.ndarray) -> np.ndarray:
        """``[M, 4H]`` constant first-layer gate input of codes ``[M, 108]``."""
        z = codes.astype(self.dtype) @ self.code_w.T
        if self.code_b is not None:
            z = z + self.code_b
        return self.act(z) @ self.code_gate_w.T + self.bias[0]

    @staticmethod
    def at_goal(starts: np.ndarray, goals: np.ndarray, config: RecallConfig) -> np.ndarray:
        """Bool ``[B]``: the queries that start within the goal threshold (0 steps)."""
        d0 = np.asarray(starts, dtype=np.float64) - goals
        return (d0 * d0).sum(axis=1) <= config.goal_threshold ** 2

    def run(self, gate_const: np.ndarray, starts: np.ndarray, goals: np.ndarray,
            config: RecallConfig, images: np.ndarray | None = None,
            image_index: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Recall for ``B`` queries.

        Args:
            gate_const: ``[B, 4H]`` or ``[1, 4H]`` (one map for all).
            starts, goals: ``[B, 2]``.
            images: float32 ``[M, N, N]`` C-contiguous, the maps' images (the local view's
                input; required when the model has one, else ignored); image_index: int64
                ``[B]`` the image of each query (see :func:`view_inputs`).

        Returns:
            nodes ``[B, max_steps, 2]`` (undefined after each query's last step), steps
            ``[B]``, reached ``[B]``.
        """
        dt = self.dtype
        b, h, hp, hq = starts.shape[0], self.hidden, self.path_hidden, self.patch_hidden
        layers = len(self.fused_t)
        if hq and (images is None or image_index is None):
            raise RecallError("this model's local view needs images and image_index")
        # Read only when the model has a local view (hq), so set then (checked above).
        view_images, view_index = cast(np.ndarray, images), cast(np.ndarray, image_index)
        goals = goals.astype(dt)
        prev = starts.astype(dt)
        goal_part = goals @ self.path_goal_t
        if self.path_b is not None:
            goal_part = goal_part + self.path_b
        # Per layer input buffer [B, in + H]: the layer's input, then its previous hidden state.
        bufs = [np.zeros((b, (hp + hq if k == 0 else h) + h), dtype=dt) for k in range(layers)]
        cells = [np.zeros((b, h), dtype=dt) for _ in range(layers)]
        nodes = np.full((b, config.max_steps, 2), np.nan, dtype=np.float64)
        steps = np.full(b, config.max_steps, dtype=np.int64)
        reached = np.zeros(b, dtype=bool)
        active = np.ones(b, dtype=bool)
        thr2 = config.goal_threshold ** 2
        at_goal = self.at_goal(starts, goals, config)
        if at_goal.any():
            reached[at_goal], steps[at_goal], active[at_goal] = True, 0, False
        # Every buffer and every view of one is made once, before the loop: per step only
        # in-place products and element-wise ops remain (numpy's per-call overhead, not the
        # arithmetic, is most of a single query's time).
        tanh_c = np.empty((b, h), dtype=dt)
        mix = np.empty((b, h), dtype=dt)
        z = np.empty((b, hp), dtype=dt)
        path_in = bufs[0][:, :hp]
        patch_in = bufs[0][:, hp:hp + hq]
        per_layer = []
        for layer in range(layers):
            gates = np.empty((b, 4 * h), dtype=dt)
            sig = np.empty((b, 3 * h), dtype=dt)
            slot = bufs[layer][:, -h:]
            per_layer.append((bufs[layer], self.fused_t[layer], gates,
                              gate_const if layer == 0 else self.bias[layer],
                              gates[:, :3 * h], gates[:, 3 * h:], sig, sig[:, :h],
                              sig[:, h:2 * h], sig[:, 2 * h:], cells[layer], slot,
                              bufs[layer + 1][:, :h] if layer + 1 < layers else None))
        prev = np.array(prev, dtype=dt)
        out = np.empty((b, 2), dtype=dt)
        diff = np.empty((b, 2), dtype=dt)
        act, head_t, head_b = self.act, self.head_t, self.head_b
        residual, from_cell = self.output_mode == "residual", self.output_mode == "cell"
        if from_cell:   # networks.cell_centres, the same float operations
            cell_size, half, one = dt(2.0 / view_images.shape[-1]), dt(0.5), dt(1.0)
        k_hyp = self.hypotheses
        head_out = np.empty((b, head_t.shape[1]), dtype=dt)
        rows = np.arange(b)
        for k in range(config.max_steps if active.any() else 0):
            np.matmul(prev, self.path_prev_t, out=z)
            z += goal_part
            act(z, out=path_in)
            if hq:
                view_cells = self.local_view(prev, view_images, view_index, patch_in)
            for (buf, weight, gates, const, g_sig, g_cand, sig, s_in, s_forget, s_out, c, slot,
                 next_in) in per_layer:
                np.matmul(buf, weight, out=gates)
                gates += const
                np.tanh(gates, out=gates)
                np.multiply(g_sig, 0.5, out=sig)
                sig += 0.5
                c *= s_forget
                np.multiply(s_in, g_cand, out=mix)
                c += mix
                np.tanh(c, out=tanh_c)
                # The hidden state goes straight into this layer's recurrent slot and the next
                # layer's input slot.
                np.multiply(s_out, tanh_c, out=slot)
                if next_in is not None:
                    next_in[...] = slot
            if k_hyp == 1:
                np.matmul(slot, head_t, out=out)
                if head_b is not None:
                    out += head_b
            else:  # follow the best-scored hypothesis
                np.matmul(slot, head_t, out=head_out)
                if head_b is not None:
                    head_out += head_b
                best = head_out[:, 2 * k_hyp:].argmax(axis=1)
                out[...] = head_out[:, :2 * k_hyp].reshape(b, k_hyp, 2)[rows, best]
            if residual:
                out += prev
            elif from_cell:
                out += (view_cells + half) * cell_size - one    # the cells of this step's view
            nodes[:, k] = out
            np.subtract(out, goals, out=diff)
            diff *= diff
            close = diff.sum(axis=1) <= thr2
            close &= active
            if close.any():
                steps[close], reached[close] = k + 1, True
                active &= ~close
                if not active.any():
                    break
            prev, out = out, prev
        return nodes, steps, reached


def view_inputs(images: np.ndarray, image_index: np.ndarray | None, b: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The local view's images float32 ``[M, N, N]`` and int64 index ``[B]`` (None: all the
    first image), checked."""
    images = np.ascontiguousarray(images, dtype=np.float32)
    if images.ndim != 3 or images.shape[1] != images.shape[2]:
        raise RecallError(f"images must be [M, N, N], got {images.shape}")
    index = (np.zeros(b, dtype=np.int64) if image_index is None
             else np.ascontiguousarray(image_index, dtype=np.int64))
    if index.shape != (b,) or (b and (index.min() < 0 or index.max() >= images.shape[0])):
        raise RecallError(f"image_index must be [{b}] indices into {images.shape[0]} images")
    return images, index
