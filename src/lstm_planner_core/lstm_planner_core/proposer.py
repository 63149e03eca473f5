"""The planner's network stage: the seam (:class:`PathProposer`), the real CAE + LSTM one,
and :func:`load_proposer`, which opens either kind of model directory.

The only module of the planner that touches torch and recall.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Protocol, Sequence

import numpy as np

from lstm_planner_core.checkpoint import (
    MODEL_FILE,
    CheckpointError,
    PathModel,
    checkpoint_data,
    format_of,
    load_model,
)
from lstm_planner_core.devices import device_name
from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.frames import NetworkFrame
from lstm_planner_core.map_context import MapContext
from lstm_planner_core.planner_config import PlannerConfig
from lstm_planner_core.recall import Recaller, model_recall_config
from lstm_planner_core.symmetric_recall import MAX_ATTEMPTS, SymmetricContexts, recall_under


class ModelLoadError(LstmPlannerError, RuntimeError):
    """Raised when a model directory is missing, incomplete or holds a corrupt checkpoint."""


class PathProposer(Protocol):
    """The network stage of the planner (the seam that tests use to inject bad proposals).

    Attributes:
        attempts: how many different proposals it can make per query (attempt ``0`` to
            ``attempts - 1``); 1 when it always proposes the same.

    A proposer may also name ``recall_step_cost``: one recalled node in search expansions, the
    price the network policy puts on its work (:mod:`lstm_planner_core.network_policy`;
    without it, the shipped networks' :data:`~lstm_planner_core.network_policy.
    RECALL_STEP_COST`).
    """

    attempts: int

    def propose(self, context: MapContext, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> Sequence[np.ndarray]:
        """Propose one path per query, all queries of one map at once.

        Args:
            context: the map's cached context (image, frame, ``extras`` for per-map state).
            starts_m: float64 ``[N, 2]`` starts (world metres, inside the map and free).
            goals_m: float64 ``[N, 2]`` goals (world metres, inside the map and free).
            attempt: which proposal (``0 <= attempt < attempts``); the planner asks for the
                next one for the queries whose proposal collided.

        Returns:
            N arrays float ``[T_i, 2]`` in world metres, start first and goal last; the planner
            pins the first and last node to the exact start and goal, so they may differ from
            them by rounding. Any other content (NaN, nodes in obstacles) is caught by the
            check.
        """
        ...


class NetworkProposer:
    """The real network stage: the CAE + LSTM of a trained model, recalled in numpy (or C).

    Per map, the CAE code of the map's network image and the constant gate input it gives are
    computed once and kept in the map context (for each symmetry the attempts use, on first
    use). All queries of one call are recalled in one batched pass (a single query is a batch
    of one: the same engine, the same path); attempt ``k`` recalls them on the map under the
    ``k``-th symmetry of :data:`lstm_planner_core.symmetric_recall.PROPOSAL_ORDER`. The goal
    threshold is ``goal_tolerance_m`` in network units, but never below one network cell, the
    finest distance the network can resolve on a large map; the node that comes within it is
    replaced by the goal. The step limit is the checkpoint's unless the config sets one.
    """

    _EXTRAS_KEY = "recall_contexts"
    attempts = MAX_ATTEMPTS

    def __init__(self, model: PathModel, config: PlannerConfig = PlannerConfig()) -> None:
        self.model = model
        self.config = config
        self._recallers: dict[float, Recaller] = {}
        self._lock = threading.Lock()

    @classmethod
    def from_model_dir(cls, path: str | Path,
                       config: PlannerConfig = PlannerConfig()) -> "NetworkProposer":
        """Load the model in directory (or checkpoint file) ``path`` onto ``config.device``.

        Raises:
            ModelLoadError: missing, incomplete or corrupt model, or an unusable device.
        """
        model_path = Path(path)
        if not model_path.exists():
            raise ModelLoadError(f"model not found: {model_path} does not exist")
        try:
            model = load_model(model_path, map_location=device_name(config.device))
        except (CheckpointError, OSError, RuntimeError, ValueError) as exc:
            # torch's messages run over many lines; the first one says what is wrong.
            reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise ModelLoadError(f"cannot load the model in {model_path}: {reason}") from exc
        return cls(model, config)

    def reconfigured(self, config: PlannerConfig) -> "NetworkProposer":
        """The same loaded model under another config (no reload)."""
        return NetworkProposer(self.model, config)

    @property
    def max_steps(self) -> int:
        """The recall step limit in use (the config's, else the checkpoint's)."""
        return model_recall_config(self.model, max_steps=self.config.max_recall_steps).max_steps

    def _recaller(self, frame: NetworkFrame) -> Recaller:
        threshold = max(frame.length_to_net(self.config.goal_tolerance_m),
                        2.0 / frame.net_size_cells)
        with self._lock:
            recaller = self._recallers.get(threshold)
            if recaller is None:
                # The node that came within the tolerance is replaced by the goal itself: kept,
                # it can lie just past the goal, and the path would end with a step back.
                recaller = Recaller(self.model, model_recall_config(
                    self.model, goal_threshold=threshold,
                    max_steps=self.config.max_recall_steps, keep_final_node=False,
                    threads=self.config.recall_threads))
                self._recallers[threshold] = recaller
            return recaller

    def propose(self, context: MapContext, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> list[np.ndarray]:
        """Recall one path per query (world metres), all queries in one batched pass, on the
        map under attempt ``attempt``'s symmetry."""
        recaller = self._recaller(context.frame)
        contexts = context.extras.get(self._EXTRAS_KEY)
        if contexts is None:
            contexts = SymmetricContexts(recaller, context.image, context.frame)
            context.extras[self._EXTRAS_KEY] = contexts
        frame = context.frame
        batch = recall_under(recaller, contexts, frame.world_to_net(starts_m),
                             frame.world_to_net(goals_m), attempt)
        world = frame.net_to_world(batch.paths)      # one transform for the padded batch
        return [world[i, :n] for i, n in enumerate(batch.lengths.tolist())]


def load_proposer(path: str | Path, config: PlannerConfig = PlannerConfig()) -> PathProposer:
    """The network stage of the model in directory (or checkpoint file) ``path``: the CAE +
    LSTM of the paper's design (:class:`NetworkProposer`), or the scale-free recall network
    with its eight attempts, from either end of the query on four grid symmetries
    (:class:`lstm_planner_core.scale_free.attempts.SymmetricScaleFree`) and following the
    map's coarse route (of the checkpoint's block side) when ``config.coarse_route`` is on,
    told apart by the checkpoint's own ``format``.

    Raises:
        ModelLoadError: missing, incomplete or corrupt model, or an unusable device.
    """
    model_path = Path(path)
    file = model_path / MODEL_FILE if model_path.is_dir() else model_path
    from lstm_planner_core.scale_free.train import CHECKPOINT_FORMAT
    data = checkpoint_data(file) if file.is_file() else None
    if format_of(data) == CHECKPOINT_FORMAT:
        from lstm_planner_core.scale_free.attempts import SymmetricScaleFree
        from lstm_planner_core.scale_free.config import ScaleFreeError
        from lstm_planner_core.scale_free.recall import ScaleFreeRecaller
        from lstm_planner_core.scale_free.train import (
            checked_payload,
            network_of_checkpoint,
            route_of_checkpoint,
        )
        try:
            payload = checked_payload(data, file)
            route = route_of_checkpoint(payload) if config.coarse_route else None
            return SymmetricScaleFree(ScaleFreeRecaller(network_of_checkpoint(payload),
                                                        route=route))
        except (ScaleFreeError, OSError, RuntimeError) as exc:
            reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise ModelLoadError(f"cannot load the model in {model_path}: {reason}") from exc
    return NetworkProposer.from_model_dir(model_path, config)
