"""The planner node's one planning thread: a bounded FIFO of service calls, newest goal wins.

Planning is serial (one planner, one thread), but callers arrive concurrently: many
``plan_path`` clients at once, and bursts of goals on ``goal_pose``. :class:`PlanWorker`
decides who waits, who is planned and who is told no, so that nothing is dropped silently:

- **Service calls** (:meth:`PlanWorker.call`) wait in a FIFO of at most ``max_queued``
  (waiting + being planned). A call that finds it full is answered at once with
  :attr:`Admission.OVERLOADED` (the node turns that into PlanPath's OVERLOADED code), never
  queued without bound or left unanswered. The caller's thread blocks until its job ran; the
  node gives its executor ``max_queued`` + :data:`SPARE_THREADS` threads, so the spare ones keep
  answering (overloaded calls, maps, goals) while the queue is full.
- **Goals** (:meth:`PlanWorker.submit_goal`): the newest goal preempts older ones. A goal still
  waiting when a newer one arrives is dropped; a goal whose plan finishes after a newer one
  arrived is not delivered (its plan is stale). Both count as *preempted*; the plan of the
  newest goal is always planned and delivered.
- The two alternate when both wait, so neither starves the other.

No rclpy in here: the node wires ROS in, and the tests drive this class directly.
"""

from __future__ import annotations

import enum
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

T = TypeVar("T")
R = TypeVar("R")

# Executor threads beyond max_queued that stay free while the queue is full.
SPARE_THREADS = 4
DEFAULT_MAX_QUEUED = 32


class Admission(enum.Enum):
    """What became of a service call."""

    DONE = "done"              # the job ran; ``value`` is its result
    OVERLOADED = "overloaded"  # refused at once: max_queued calls were already waiting
    STOPPED = "stopped"        # the worker stopped before the job could run


@dataclass(frozen=True)
class CallOutcome(Generic[T]):
    """The outcome of :meth:`PlanWorker.call`: admission, and the job's result when DONE."""

    admission: Admission
    value: T | None = None


@dataclass(frozen=True)
class PlanWorkerStats:
    """Counters since start.

    Attributes:
        calls_done: service calls planned and answered.
        calls_overloaded: service calls refused at once because the queue was full.
        calls_queued: service calls waiting or being planned now.
        goals_received: goals submitted.
        goals_planned: goals whose plan was delivered.
        goals_preempted: goals dropped or not delivered because a newer goal arrived.
    """

    calls_done: int
    calls_overloaded: int
    calls_queued: int
    goals_received: int
    goals_planned: int
    goals_preempted: int


class _Call:
    """One queued service call: its job, and where the result goes."""

    __slots__ = ("job", "done", "value", "error", "ran")

    def __init__(self, job: Callable[[], Any]) -> None:
        self.job = job
        self.done = threading.Event()
        self.value: Any = None
        self.error: BaseException | None = None
        self.ran = False


def _done_job() -> None:
    """What a call's job becomes once it ran (the job and its request are released)."""


@dataclass(frozen=True)
class _Goal:
    """The newest goal: its sequence number, plan job and delivery."""

    seq: int
    plan: Callable[[], Any]
    deliver: Callable[[Any], None]


class PlanWorker:
    """A planning thread serving a bounded FIFO of calls and a newest-wins goal slot."""

    def __init__(self, max_queued: int = DEFAULT_MAX_QUEUED, name: str = "planner",
                 on_goal_error: Callable[[BaseException], None] | None = None) -> None:
        """Start the thread.

        Args:
            max_queued: most service calls waiting or being planned at once (>= 1).
            name: the thread's name.
            on_goal_error: called with an exception a goal's plan or delivery raised (the
                thread goes on serving).

        Raises:
            ValueError: ``max_queued`` < 1.
        """
        if isinstance(max_queued, bool) or int(max_queued) < 1:
            raise ValueError(f"max_queued must be >= 1, got {max_queued!r}")
        self.max_queued = int(max_queued)
        self._on_goal_error = on_goal_error
        self._cond = threading.Condition()
        self._calls: deque[_Call] = deque()
        self._outstanding = 0
        self._goal: _Goal | None = None
        self._goal_seq = 0
        self._stopped = False
        self._serve_goal_next = False
        self._counts = {"calls_done": 0, "calls_overloaded": 0, "goals_received": 0,
                        "goals_planned": 0, "goals_preempted": 0}
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    # --- callers -------------------------------------------------------------------------

    def call(self, job: Callable[[], T]) -> CallOutcome[T]:
        """Run ``job`` on the planning thread and wait for it; OVERLOADED at once when full.

        An exception raised by ``job`` is raised here, in the caller's thread.
        """
        item = _Call(job)
        with self._cond:
            if self._stopped:
                return CallOutcome(Admission.STOPPED)
            if self._outstanding >= self.max_queued:
                self._counts["calls_overloaded"] += 1
                return CallOutcome(Admission.OVERLOADED)
            self._outstanding += 1
            self._calls.append(item)
            self._cond.notify_all()
        item.done.wait()
        if item.error is not None:
            raise item.error
        if not item.ran:
            return CallOutcome(Admission.STOPPED)
        return CallOutcome(Admission.DONE, item.value)

    def submit_goal(self, plan: Callable[[], R], deliver: Callable[[R], None]) -> None:
        """Plan a goal on the planning thread, preempting any older goal.

        ``deliver(result)`` runs on the planning thread, only if no newer goal arrived while
        ``plan()`` ran.
        """
        with self._cond:
            if self._stopped:
                return
            self._counts["goals_received"] += 1
            if self._goal is not None:
                self._counts["goals_preempted"] += 1
            self._goal_seq += 1
            self._goal = _Goal(self._goal_seq, plan, deliver)
            self._cond.notify_all()

    def stats(self) -> PlanWorkerStats:
        """A snapshot of the counters."""
        with self._cond:
            return PlanWorkerStats(calls_queued=self._outstanding, **self._counts)

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the thread after the job in progress; waiting calls get STOPPED."""
        with self._cond:
            self._stopped = True
            pending = list(self._calls)
            self._calls.clear()
            self._goal = None
            self._cond.notify_all()
        for item in pending:
            item.done.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    # --- the planning thread -------------------------------------------------------------

    def _next(self) -> _Call | _Goal | None:
        """The next thing to plan (waits for one); None once stopped."""
        with self._cond:
            while not self._stopped and not self._calls and self._goal is None:
                self._cond.wait()
            if self._stopped:
                return None
            take_goal = self._goal is not None and (self._serve_goal_next or not self._calls)
            self._serve_goal_next = not take_goal
            if take_goal:
                goal, self._goal = self._goal, None
                return goal
            return self._calls.popleft()

    def _run(self) -> None:
        while True:
            item = self._next()
            if item is None:
                return
            if isinstance(item, _Call):
                self._run_call(item)
            else:
                self._run_goal(item)
            # Drop the job before waiting: it holds the request (maybe a 100 MB map).
            del item

    def _run_call(self, item: _Call) -> None:
        try:
            item.value = item.job()
            item.ran = True
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
            item.error = exc
        finally:
            item.job = _done_job
            with self._cond:
                self._outstanding -= 1
                self._counts["calls_done"] += 1
            item.done.set()

    def _run_goal(self, goal: _Goal) -> None:
        try:
            result = goal.plan()
            with self._cond:
                stale = self._goal_seq != goal.seq
                self._counts["goals_preempted" if stale else "goals_planned"] += 1
            if not stale:
                goal.deliver(result)
        except Exception as exc:  # noqa: BLE001 - one bad goal must not end the thread
            if self._on_goal_error is not None:
                self._on_goal_error(exc)
