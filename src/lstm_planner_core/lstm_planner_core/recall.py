"""Path recall (section 3.4): from the start, recall nodes until one is within a threshold of
the goal (or a step limit), then join the goal.

One engine serves single queries and batches alike (a batch is one forward pass per step over
all its queries), so a batch gives the same paths as the queries one by one. The engine runs
the trained :class:`~lstm_planner_core.networks.PathLSTM` with its weights copied to numpy
(float32 by default), in inference only: no dropout, no gradients, no randomness, so the same
inputs give the same path, bit for bit. Two implementations of the step loop: numpy (the
reference, and float64) and a compiled C kernel (:mod:`lstm_planner_core.native_recall`,
float32, the default where a C compiler is found: ``RecallConfig.engine``).

Speed: the code branch of the network has no recurrence, so its contribution to the first LSTM
layer's gates (plus all constant biases) is computed once per map (:class:`MapContext`); the
goal's contribution to the path branch once per query. What is left per step is one fused
matrix product per LSTM layer and a dozen element-wise ops. Measured on the 2-core dev
machine, paper-size network (2 x 120), one thread: numpy ~31 us per step (~10 us of it the two
matrix-vector products, the rest numpy's per-call overhead), 0.34 ms for 11 steps, ~68 us per
query in batches of 1000; the C kernel ~8 us per step (it streams the 0.9 MB of weights from
cache once per step, for up to 16 queries at a time), ~0.12 ms for the shipped 8-node model's
7 steps with the Python around it, ~3.7 us per query-step in batches (26 us for 7 steps).
~1.5 ms per map context. A model with a local view (``PathLSTMConfig.patch_size``) also
gathers the P x P cells around each query's node every step, in both engines (the context keeps
the map image for it). For a process that recalls
single queries, run torch with one thread and preferably ``OPENBLAS_NUM_THREADS=1`` (threaded
BLAS only contends on such tiny products; the CAE encode took ~100 ms with 2 torch threads on
a loaded machine vs ~1 ms).

Everything here is in the network frame (normalised ``[-1, 1]^2``, see
:mod:`lstm_planner_core.frames`): points are float64 ``[..., 2]``, images float32
``[100, 100]``. :meth:`Recaller.context_for_map` and :meth:`Recaller.recall_world` wrap the
frame transform for callers that hold world maps and points.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch

from lstm_planner_core.checkpoint import PathModel
from lstm_planner_core.frames import NetworkFrame
from lstm_planner_core.native_recall import NativeEngine, NativeUnavailable
from lstm_planner_core.networks import PathLSTM
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap

_DTYPES = {"float32": np.float32, "float64": np.float64}
_ENGINES = ("auto", "numpy", "native")
LOG = logging.getLogger(__name__)


class RecallError(ValueError):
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
        if not np.isfinite(self.goal_threshold) or self.goal_threshold <= 0:
            raise RecallError(f"goal_threshold must be > 0, got {self.goal_threshold}")
        if self.max_steps < 1:
            raise RecallError(f"max_steps must be >= 1, got {self.max_steps}")
        if self.dtype not in _DTYPES:
            raise RecallError(f"dtype must be one of {sorted(_DTYPES)}, got {self.dtype!r}")
        if isinstance(self.threads, bool) or not isinstance(self.threads, int) \
                or self.threads < 1:
            raise RecallError(f"threads must be an integer >= 1, got {self.threads!r}")
        if self.engine not in _ENGINES:
            raise RecallError(f"engine must be one of {list(_ENGINES)}, got {self.engine!r}")


@dataclass(frozen=True, eq=False)
class MapContext:
    """What recall precomputes for one map.

    Attributes:
        code: float32 ``[108]`` the CAE code of the map's image.
        gate_const: ``[4 * hidden]`` constant part of the first LSTM layer's gate inputs.
        frame: the map's network frame, when built from a world map (else None).
        image: float32 ``[100, 100]`` the network image, kept for a model with a local view
            (``PathLSTMConfig.patch_size > 0``; else None).
    """

    code: np.ndarray
    gate_const: np.ndarray
    frame: NetworkFrame | None = None
    image: np.ndarray | None = None


@dataclass(frozen=True)
class RecallResult:
    """One recalled path.

    Attributes:
        path: float64 ``[T, 2]``: the start, the recalled nodes, the goal (T >= 2).
        reached_goal: whether a node came within the threshold before the step limit.
        steps: number of network steps run.
    """

    path: np.ndarray
    reached_goal: bool
    steps: int


@dataclass(frozen=True)
class BatchRecallResult:
    """Recalled paths of a batch, padded.

    Attributes:
        paths: float64 ``[B, max_steps + 2, 2]``; row ``i`` holds ``lengths[i]`` points
            (start, nodes, goal), the rest is NaN.
        lengths: int64 ``[B]`` points per path.
        reached_goal: bool ``[B]``.
        steps: int64 ``[B]`` network steps run per query.
    """

    paths: np.ndarray
    lengths: np.ndarray
    reached_goal: np.ndarray
    steps: np.ndarray

    def __len__(self) -> int:
        return int(self.lengths.shape[0])

    def path(self, i: int) -> np.ndarray:
        """Path ``i`` as ``[T_i, 2]``."""
        return self.paths[i, :self.lengths[i]]

    def as_list(self) -> list[np.ndarray]:
        """All paths as a list of ``[T_i, 2]`` arrays."""
        return [self.path(i) for i in range(len(self))]

    def result(self, i: int) -> RecallResult:
        """Query ``i`` as a :class:`RecallResult`."""
        return RecallResult(path=self.path(i).copy(), reached_goal=bool(self.reached_goal[i]),
                            steps=int(self.steps[i]))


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


class _Engine:
    """The path LSTM's recall steps in numpy (weights copied once, float64 or float32)."""

    def __init__(self, lstm: PathLSTM, dtype: type) -> None:
        cfg = lstm.config
        self.dtype = dtype
        self.output_mode = cfg.output_mode
        self.act_name = cfg.branch_activation
        self.act = _act(cfg.branch_activation)
        self.hidden = cfg.hidden_size
        self.code_hidden = cfg.code_hidden
        self.path_hidden = cfg.path_hidden

        def arr(t: torch.Tensor | None) -> np.ndarray | None:
            return None if t is None else t.detach().cpu().double().numpy().astype(dtype)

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
                ``[B]`` the image of each query (see :func:`_view_inputs`).

        Returns:
            nodes ``[B, max_steps, 2]`` (undefined after each query's last step), steps
            ``[B]``, reached ``[B]``.
        """
        dt = self.dtype
        b, h, hp, hq = starts.shape[0], self.hidden, self.path_hidden, self.patch_hidden
        layers = len(self.fused_t)
        if hq and (images is None or image_index is None):
            raise RecallError("this model's local view needs images and image_index")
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
            cell_size, half, one = dt(2.0 / images.shape[-1]), dt(0.5), dt(1.0)
        k_hyp = self.hypotheses
        head_out = np.empty((b, head_t.shape[1]), dtype=dt)
        rows = np.arange(b)
        for k in range(config.max_steps if active.any() else 0):
            np.matmul(prev, self.path_prev_t, out=z)
            z += goal_part
            act(z, out=path_in)
            if hq:
                cells = self.local_view(prev, images, image_index, patch_in)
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
                out += (cells + half) * cell_size - one     # the cells of this step's view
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


def _view_inputs(images: np.ndarray, image_index: np.ndarray | None, b: int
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


def _make_engine(lstm: PathLSTM, config: RecallConfig) -> "_Engine | NativeEngine":
    """The engine ``config.engine`` asks for (``auto``: native where it builds)."""
    engine = _Engine(lstm, _DTYPES[config.dtype])
    if config.engine == "numpy":
        return engine
    try:
        return NativeEngine(engine)
    except NativeUnavailable as exc:
        if config.engine == "native":
            raise RecallError(f"the native recall engine is unavailable: {exc}") from exc
        LOG.info("native recall unavailable (%s); using numpy", exc)
        return engine


def _points(arr: np.ndarray, name: str) -> np.ndarray:
    out = np.asarray(arr, dtype=np.float64)
    if out.ndim == 1:
        out = out[None, :]
    if out.ndim != 2 or out.shape[1] != 2:
        raise RecallError(f"{name} must be [B, 2] (or [2]), got {np.asarray(arr).shape}")
    return out


class Recaller:
    """Recalls paths with a trained model; thread-compatible, holds no per-query state.

    Example::

        model = load_model("models/paper")                # checkpoint.load_model
        recaller = Recaller(model, RecallConfig())
        ctx = recaller.context(image)                      # image float32 [100, 100]
        res = recaller.recall(ctx, start_net, goal_net)    # RecallResult, path [T, 2]
        batch = recaller.recall_batch(starts, goals, contexts=ctx)   # BatchRecallResult
    """

    def __init__(self, model: PathModel, config: RecallConfig = RecallConfig()) -> None:
        self.model = model
        self.config = config
        self._engine = _make_engine(model.lstm, config)

    @property
    def engine(self) -> str:
        """The engine in use: ``numpy`` or ``native``."""
        return "numpy" if isinstance(self._engine, _Engine) else "native"

    def encode(self, images: np.ndarray) -> np.ndarray:
        """Codes float32 ``[M, 108]`` of images float32 ``[M, 100, 100]`` (or one image)."""
        imgs = np.asarray(images, dtype=np.float32)
        size = self.model.cae.config.image_size
        if imgs.ndim == 2:
            imgs = imgs[None]
        if imgs.ndim != 3 or imgs.shape[1:] != (size, size):
            raise RecallError(f"images must be [M, {size}, {size}], got {imgs.shape}")
        cae = self.model.cae
        device = next(cae.parameters()).device
        if not imgs.flags.writeable:     # torch refuses to wrap read-only memory
            imgs = imgs.copy()
        with torch.no_grad():
            codes = cae.encode(torch.from_numpy(imgs).to(device))
        return codes.cpu().numpy().astype(np.float32)

    @property
    def needs_image(self) -> bool:
        """Whether the model looks at the map around each node (``patch_size > 0``): its
        contexts then keep the map image."""
        return self.model.lstm.config.patch_size > 0

    def context(self, image: np.ndarray | None = None, code: np.ndarray | None = None,
                frame: NetworkFrame | None = None) -> MapContext:
        """Precompute a map's :class:`MapContext` from its image ``[100, 100]`` or code.

        With both, the code is used as given (not encoded again). A model with a local view
        (:attr:`needs_image`) needs the image.
        """
        if image is None and code is None:
            raise RecallError("give an image or a code")
        if image is None and self.needs_image:
            raise RecallError("this model looks at the map around each node (patch_size > 0): "
                              "give the map image")
        c = self.encode(image)[0] if code is None else np.asarray(code, dtype=np.float32)
        if c.shape != (self.model.lstm.config.code_size,):
            raise RecallError(f"code must be [{self.model.lstm.config.code_size}], "
                              f"got {c.shape}")
        kept = None
        if self.needs_image:
            size = self.model.cae.config.image_size
            kept = np.ascontiguousarray(image, dtype=np.float32)
            if kept.shape != (size, size):
                raise RecallError(f"image must be [{size}, {size}], got {kept.shape}")
        return MapContext(code=c, gate_const=self._engine.gate_const(c[None])[0], frame=frame,
                          image=kept)

    def context_for_map(self, occupancy: OccupancyMap,
                        blocking: BlockingConfig = BlockingConfig()) -> MapContext:
        """The context of a world map: its network-frame image under ``blocking``."""
        frame = NetworkFrame.for_map(occupancy)
        return self.context(image=frame.image(occupancy.blocked(blocking)), frame=frame)

    def recall(self, context: MapContext, start: np.ndarray, goal: np.ndarray) -> RecallResult:
        """Recall one path from ``start`` ``[2]`` to ``goal`` ``[2]`` (network frame)."""
        s, g = _points(start, "start"), _points(goal, "goal")
        if s.shape[0] != 1 or g.shape[0] != 1:
            raise RecallError("recall takes one start and one goal; use recall_batch")
        images, index = self._batch_images(context, 1)
        return self._finish(*self._engine.run(context.gate_const[None], s, g, self.config,
                                              images, index), s, g).result(0)

    def recall_world(self, context: MapContext, start_m: np.ndarray,
                     goal_m: np.ndarray) -> RecallResult:
        """:meth:`recall` with world points (metres) in and out; needs a context with a frame."""
        if context.frame is None:
            raise RecallError("recall_world needs a context from context_for_map")
        res = self.recall(context, context.frame.world_to_net(start_m),
                          context.frame.world_to_net(goal_m))
        path = context.frame.net_to_world(res.path)
        # The endpoints are the caller's own points, exactly.
        path[0], path[-1] = np.asarray(start_m, dtype=np.float64), np.asarray(goal_m,
                                                                             dtype=np.float64)
        return RecallResult(path=path, reached_goal=res.reached_goal, steps=res.steps)

    def recall_batch(self, starts: np.ndarray, goals: np.ndarray,
                     contexts: MapContext | list[MapContext] | None = None,
                     codes: np.ndarray | None = None,
                     chunk: int = 4096) -> BatchRecallResult:
        """Recall ``B`` paths in batched forward passes.

        Args:
            starts, goals: ``[B, 2]`` network-frame points.
            contexts: one context for all queries, or a list of ``B`` contexts.
            codes: alternatively float ``[108]`` (one map) or ``[B, 108]`` codes (not for a
                model with a local view: it needs the images of the contexts).
            chunk: queries per forward pass (bounds memory).
        """
        s, g = _points(starts, "starts"), _points(goals, "goals")
        if s.shape != g.shape:
            raise RecallError(f"starts {s.shape} and goals {g.shape} differ")
        consts = self._batch_consts(contexts, codes, s.shape[0])
        images, image_index = self._batch_images(contexts, s.shape[0])
        parts = []
        for lo in range(0, s.shape[0], max(1, chunk)):
            hi = lo + max(1, chunk)
            gc = consts if consts.shape[0] == 1 else consts[lo:hi]
            index = None if image_index is None else image_index[lo:hi]
            parts.append(self._engine.run(gc, s[lo:hi], g[lo:hi], self.config, images, index))
        if not parts:
            empty = np.zeros((0, self.config.max_steps, 2))
            return self._finish(empty, np.zeros(0, np.int64), np.zeros(0, bool), s, g)
        return self._finish(np.concatenate([p[0] for p in parts]),
                            np.concatenate([p[1] for p in parts]),
                            np.concatenate([p[2] for p in parts]), s, g)

    def _batch_consts(self, contexts: MapContext | list[MapContext] | None,
                      codes: np.ndarray | None, n: int) -> np.ndarray:
        if (contexts is None) == (codes is None):
            raise RecallError("give exactly one of contexts and codes")
        if isinstance(contexts, MapContext):
            return contexts.gate_const[None]
        if contexts is not None:
            if len(contexts) != n:
                raise RecallError(f"{len(contexts)} contexts for {n} queries")
            return np.stack([c.gate_const for c in contexts]) if n else np.zeros((0, 1))
        c = np.asarray(codes, dtype=np.float32)
        size = self.model.lstm.config.code_size
        if c.ndim == 1:
            c = c[None]
        if c.ndim != 2 or c.shape[1] != size or c.shape[0] not in (1, n):
            raise RecallError(f"codes must be [{size}] or [{n}, {size}], got {c.shape}")
        return self._engine.gate_const(c)

    def _batch_images(self, contexts: MapContext | list[MapContext] | None, n: int
                      ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The local view's images ``[M, N, N]`` (each distinct context's once) and the index
        ``[B]`` of each query's; ``(None, None)`` for a model without a local view."""
        if not self.needs_image or n == 0:
            return None, None
        if contexts is None:
            raise RecallError("this model looks at the map around each node (patch_size > 0): "
                              "recall it with contexts, not codes")
        if isinstance(contexts, MapContext):
            contexts = [contexts]
        slots: dict[int, int] = {}
        index = np.array([slots.setdefault(id(c), len(slots)) for c in contexts],
                         dtype=np.int64)
        unique = {id(c): c for c in contexts}
        if any(c.image is None for c in unique.values()):
            raise RecallError("a context without its map image (made for another model?)")
        images = np.stack([unique[k].image for k in slots])
        return _view_inputs(images, index if len(contexts) == n else None, n)

    def _finish(self, nodes: np.ndarray, steps: np.ndarray, reached: np.ndarray,
                starts: np.ndarray, goals: np.ndarray) -> BatchRecallResult:
        """Assemble padded paths: start, nodes (the last one dropped if not kept), goal."""
        b, max_steps = nodes.shape[0], self.config.max_steps
        kept = steps.copy()
        if not self.config.keep_final_node:
            kept = np.where(reached & (steps > 0), steps - 1, steps)
        paths = np.full((b, max_steps + 2, 2), np.nan, dtype=np.float64)
        paths[:, 0] = starts
        cols = np.arange(max_steps)[None, :]
        take = cols < kept[:, None]
        paths[:, 1:max_steps + 1][take] = nodes[take]
        lengths = kept + 2
        paths[np.arange(b), lengths - 1] = goals
        return BatchRecallResult(paths=paths, lengths=lengths.astype(np.int64),
                                 reached_goal=reached, steps=steps)


def model_recall_config(model: PathModel, **overrides: object) -> RecallConfig:
    """The recall settings the model was trained and validated with (its checkpoint's
    training config), with ``overrides`` applied; defaults where the checkpoint has none.

    Raises:
        RecallError: an override or stored value is invalid or unknown.
    """
    stored = model.provenance.train_config.get("recall", {})
    values = {k: v for k, v in dict(stored).items() if k in RecallConfig.__dataclass_fields__}
    unknown = sorted(set(overrides) - set(RecallConfig.__dataclass_fields__))
    if unknown:
        raise RecallError(f"unknown recall settings {unknown}")
    values.update({k: v for k, v in overrides.items() if v is not None})
    return RecallConfig(**values)
