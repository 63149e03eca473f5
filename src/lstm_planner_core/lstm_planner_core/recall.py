"""Path recall (section 3.4): from the start, recall nodes until one is within a threshold of
the goal (or a step limit), then join the goal.

One engine serves single queries and batches alike (a batch is one forward pass per step over
all its queries), so a batch gives the same paths as the queries one by one. The engine runs
the trained :class:`~lstm_planner_core.networks.PathLSTM` with its weights copied to numpy
(float32 by default), in inference only: no dropout, no gradients, no randomness, so the same
inputs give the same path, bit for bit. Two implementations of the step loop over the
weights prepared by :class:`~lstm_planner_core.recall_engine.NumpyEngine`: numpy (the
reference, and float64) and a compiled C kernel (:mod:`lstm_planner_core.native_recall`,
float32, the default where a C compiler is found: ``RecallConfig.engine``).

Speed: the code branch of the network has no recurrence, so its contribution to the first LSTM
layer's gates (plus all constant biases) is computed once per map (:class:`MapContext`); the
goal's contribution to the path branch once per query. What is left per step is one fused
matrix product per LSTM layer and a dozen element-wise ops. The C kernel streams the weights
from cache once per step for up to 16 queries at a time. A model with a local view
(``PathLSTMConfig.patch_size``) also gathers the P x P cells around each query's node every
step, in both engines (the context keeps the map image for it). For a process that recalls
single queries, run torch with one thread and preferably ``OPENBLAS_NUM_THREADS=1`` (threaded
BLAS only contends on such tiny products).

Everything here is in the network frame (normalised ``[-1, 1]^2``, see
:mod:`lstm_planner_core.frames`): points are float64 ``[..., 2]``, images float32
``[100, 100]``. :meth:`Recaller.context_for_map` and :meth:`Recaller.recall_world` wrap the
frame transform for callers that hold world maps and points.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import cast

import numpy as np
import torch

from lstm_planner_core.checkpoint import PathModel
from lstm_planner_core.frames import NetworkFrame
from lstm_planner_core.native_recall import NativeEngine, NativeUnavailable
from lstm_planner_core.networks import PathLSTM
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.recall_engine import (
    DTYPES,
    NumpyEngine,
    RecallConfig,
    RecallError,
    view_inputs,
)

LOG = logging.getLogger(__name__)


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


def _make_engine(lstm: PathLSTM, config: RecallConfig) -> "NumpyEngine | NativeEngine":
    """The engine ``config.engine`` asks for (``auto``: native where it builds)."""
    engine = NumpyEngine(lstm, DTYPES[config.dtype])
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
        return "numpy" if isinstance(self._engine, NumpyEngine) else "native"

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
        # Without a code the image is set (checked above).
        c = (self.encode(cast(np.ndarray, image))[0] if code is None
             else np.asarray(code, dtype=np.float32))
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
        images = np.stack([cast(np.ndarray, unique[k].image) for k in slots])
        return view_inputs(images, index if len(contexts) == n else None, n)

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
