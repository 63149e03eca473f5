"""The Nav2 action ``compute_path_to_pose`` (nav2_msgs/action/ComputePathToPose) of planner_node.

Goal handling follows Nav2's planner_server (its nav2_util::SimpleActionServer):

- every goal is accepted; one goal runs at a time, and a newer goal aborts the running one
  (result UNKNOWN, "preempted by a newer goal"), as SimpleActionServer's accept_pending_goal
  does;
- a goal that arrives before any map or costmap waits for one up to ``map_wait_timeout``
  (Nav2: costmap_update_timeout), then fails with TIMEOUT; it is the one goal that can be
  "running" for long, since a plan itself takes milliseconds and is not interrupted;
- a cancel is accepted; the goal ends CANCELED (a goal whose plan already finished keeps its
  result, as in Nav2);
- the result carries the path (also published on ``plan``, like planner_server), the planning
  time, the error code and a message.

Everything runs on the node's executor (no thread of its own), so the planner is only ever
called from the executor, like the node's other callbacks. Waiting needs no thread either: the
waiting goal stays ACCEPTED until a map arrives (:meth:`ComputePathToPoseServer.surface_ready`)
or its one-shot timer fires; only then is it executed (its execute callback plans and returns).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node
from rclpy.timer import Timer

from lstm_planner_ros import conversions as conv

ACTION_NAME = "compute_path_to_pose"


@dataclass(frozen=True)
class Nav2Answer:
    """A planning answer for one goal, in Nav2's terms.

    Attributes:
        code: the ComputePathToPose error code.
        message: why it failed, or a note on success (e.g. the start escape); may be "".
        path_m: float64 ``[T, 2]`` the path (``[0, 2]`` on failure).
        frame_id: the frame of the path.
        planning_time_s: wall time spent planning.
    """

    code: int
    message: str = ""
    path_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    frame_id: str = conv.DEFAULT_MAP_FRAME
    planning_time_s: float = 0.0


class PlanningBackend(Protocol):
    """What the action server needs from the node."""

    def has_surface(self) -> bool:
        """Whether a map or costmap to plan on has arrived."""

    def compute(self, goal: Any) -> Nav2Answer:
        """Plan one ComputePathToPose goal (validation included; never raises)."""

    def map_wait_timeout_s(self) -> float:
        """How long a goal waits for a first map."""


class _Outcome(enum.Enum):
    PLAN = "plan"
    PREEMPTED = "preempted"
    TIMEOUT = "timeout"
    CANCEL = "cancel"


class ComputePathToPoseServer:
    """Serves ``compute_path_to_pose`` on a node, planning through a :class:`PlanningBackend`."""

    def __init__(self, node: Node, action_type: Any, backend: PlanningBackend,
                 name: str = ACTION_NAME) -> None:
        self._node = node
        self._name = name
        self._type = action_type
        self._backend = backend
        self._waiting: ServerGoalHandle | None = None
        self._timer: Timer | None = None
        self._latest: bytes | None = None      # uuid of the newest accepted goal
        self._server = ActionServer(node, action_type, name,
                                    execute_callback=self._unexpected_execute,
                                    goal_callback=self._on_goal,
                                    handle_accepted_callback=self._on_accepted,
                                    cancel_callback=self._on_cancel)

    @property
    def name(self) -> str:
        """The action's full name (the node's namespace applied; rcl applies no remap rules
        to action names, so resolve_service_name would report a name it is not served on)."""
        if self._name.startswith("/"):
            return self._name
        namespace = self._node.get_namespace().rstrip("/")
        return f"{namespace}/{self._name}"

    # --- goal life cycle -----------------------------------------------------------------

    def _on_goal(self, goal: Any) -> GoalResponse:
        del goal
        return GoalResponse.ACCEPT

    def _on_accepted(self, handle: ServerGoalHandle) -> None:
        """The newest goal aborts a waiting one, then plans now or waits for a map."""
        self._latest = _uuid(handle)
        if self._waiting is not None:
            previous, self._waiting = self._waiting, None
            self._stop_timer()
            self._finish(previous, _Outcome.PREEMPTED)
        if self._backend.has_surface():
            self._finish(handle, _Outcome.PLAN)
            return
        timeout = self._backend.map_wait_timeout_s()
        self._waiting = handle
        self._node.get_logger().info(
            f"{self._name}: no map or costmap yet; the goal waits up to {timeout:g} s")
        self._timer = self._node.create_timer(max(timeout, 1e-3), self._on_wait_timeout)

    def _on_cancel(self, handle: ServerGoalHandle) -> CancelResponse:
        if self._waiting is not None and _uuid(self._waiting) == _uuid(handle):
            self._waiting = None
            self._stop_timer()
            # Runs after this request has moved the goal to CANCELING.
            self._finish(handle, _Outcome.CANCEL)
        return CancelResponse.ACCEPT

    def surface_ready(self) -> None:
        """A map or costmap arrived: a waiting goal plans now."""
        if self._waiting is not None:
            handle, self._waiting = self._waiting, None
            self._stop_timer()
            self._finish(handle, _Outcome.PLAN)

    def _on_wait_timeout(self) -> None:
        self._stop_timer()
        if self._waiting is not None:
            handle, self._waiting = self._waiting, None
            self._finish(handle, _Outcome.TIMEOUT)

    def _stop_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._node.destroy_timer(self._timer)
            self._timer = None

    def _finish(self, handle: ServerGoalHandle, outcome: _Outcome) -> None:
        """Execute the goal on the executor: its callback decides and returns the result."""
        handle.execute(lambda h: self._complete(h, outcome))

    def _unexpected_execute(self, handle: ServerGoalHandle) -> Any:
        """Never used: every goal is executed through :meth:`_finish`."""
        handle.abort()
        return self._result(self._type.Result.UNKNOWN, "internal error: unexpected execute")

    # --- results -------------------------------------------------------------------------

    def _complete(self, handle: ServerGoalHandle, outcome: _Outcome) -> Any:
        """Set the goal's terminal state and return its result."""
        codes = self._type.Result
        if handle.is_cancel_requested:
            handle.canceled()
            self._log_result(codes.NONE, "canceled", canceled=True)
            return self._result(codes.NONE, "canceled")
        if outcome == _Outcome.CANCEL:     # the cancel did not (yet) reach the handle
            handle.abort()
            return self._result(codes.UNKNOWN, "canceled")
        if outcome == _Outcome.PLAN and self._latest != _uuid(handle):
            outcome = _Outcome.PREEMPTED
        if outcome == _Outcome.PREEMPTED:
            handle.abort()
            self._log_result(codes.UNKNOWN, "preempted by a newer goal")
            return self._result(codes.UNKNOWN, "preempted by a newer goal")
        if outcome == _Outcome.TIMEOUT:
            message = (f"no map or costmap arrived within "
                       f"{self._backend.map_wait_timeout_s():g} s (map_wait_timeout)")
            handle.abort()
            self._log_result(codes.TIMEOUT, message)
            return self._result(codes.TIMEOUT, message)
        answer = self._backend.compute(handle.request)
        if answer.code == codes.NONE:
            handle.succeed()
        else:
            handle.abort()
        self._log_result(answer.code, answer.message, poses=len(answer.path_m),
                         planning_time_s=answer.planning_time_s)
        return conv.compute_path_result(codes, answer.code, answer.message, answer.path_m,
                                        answer.frame_id, self._node.get_clock().now().to_msg(),
                                        answer.planning_time_s)

    def _result(self, code: int, message: str) -> Any:
        return conv.compute_path_result(self._type.Result, code, message, np.zeros((0, 2)),
                                        conv.DEFAULT_MAP_FRAME,
                                        self._node.get_clock().now().to_msg(), 0.0)

    def _log_result(self, code: int, message: str, poses: int = 0,
                    planning_time_s: float = 0.0, canceled: bool = False) -> None:
        """One log line per finished goal."""
        logger = self._node.get_logger()
        if canceled:
            logger.info(f"{self._name}: goal canceled")
        elif code == self._type.Result.NONE:
            note = f" ({message})" if message else ""
            logger.info(f"{self._name}: path of {poses} poses in "
                        f"{1e3 * planning_time_s:.1f} ms{note}")
        else:
            logger.warning(f"{self._name} failed "
                           f"[{conv.nav2_status_name(code, self._type.Result)}]: {message}")


def _uuid(handle: ServerGoalHandle) -> bytes:
    """A goal's id as bytes (the message holds a uint8 array)."""
    return bytes(handle.goal_id.uuid)
