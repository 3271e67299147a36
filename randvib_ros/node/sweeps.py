"""
The sweep action's goals: one sweep at a time, a bounded queue behind it, cancellation.

`SweepQueue` orders the goals the action server accepts (the running one, a bounded number
waiting, the rest aborted with the reason); `SweepRunner` runs one goal
(feedback, cancel between chunks, the result recorded and published).
"""

from __future__ import annotations

import collections
from collections.abc import Callable
import threading
import time

from randvib_interfaces.action import Sweep
from randvib_interfaces.msg import SweepResult
from rclpy.action import CancelResponse, GoalResponse

from randvib_ros.core.errors import RandvibError
from randvib_ros.core.sweep import SweepCancelled
from randvib_ros.messages.convert import goal_to_sweep, sweep_result_from_grid

FEEDBACK_PERIOD_S = 0.05
"""Shortest interval between two sweep feedback messages [s] (first and last always sent)."""


class SweepQueue:
    """
    The action server's goal, cancel, accepted and execute callbacks: one sweep at a time.

    Goals run in the order they were accepted, `run` computing one; at most `max_waiting`
    wait behind the running one, and a goal beyond them is aborted at once with the reason
    (an action can only reject a goal without one). Once `stopping` is set, new goals are
    rejected and a waiting goal is no longer started.
    """

    def __init__(self, run: Callable[[object], Sweep.Result], stopping: threading.Event,
                 max_waiting: int) -> None:
        self._run = run
        self._stopping = stopping
        self._max_waiting = max_waiting
        self._lock = threading.Lock()
        self._active = None
        self._waiting: collections.deque = collections.deque()
        self._overflow: set[int] = set()

    def on_goal(self, goal: Sweep.Goal) -> GoalResponse:
        """Accept goals until the node stops: a bad one ends aborted with the reason."""
        return GoalResponse.REJECT if self._stopping.is_set() else GoalResponse.ACCEPT

    def on_cancel(self, goal_handle) -> CancelResponse:
        """Accept every cancel request; the sweep stops at its next progress report."""
        return CancelResponse.ACCEPT

    def on_accepted(self, goal_handle) -> None:
        """
        Start the goal now, or after the sweeps already accepted.

        A goal beyond `max_waiting` waiting ones starts too, to be aborted at once.
        """
        with self._lock:
            start = self._active is None
            if start:
                self._active = goal_handle
            elif len(self._waiting) < self._max_waiting:
                self._waiting.append(goal_handle)
            else:
                self._overflow.add(id(goal_handle))
                start = True
        if start:
            goal_handle.execute()

    def execute(self, goal_handle) -> Sweep.Result:
        """Run one sweep goal, then start the next waiting one."""
        with self._lock:
            overflow = id(goal_handle) in self._overflow
            self._overflow.discard(id(goal_handle))
        if overflow:
            goal_handle.abort()
            return Sweep.Result(success=False, message=(
                f'sweep queue full: {self._max_waiting} goals wait already; send it later'))
        try:
            return self._run(goal_handle)
        finally:
            # rclpy keeps the goal handle, and with it the request, for the action's
            # result_timeout (10 s): its arrays go now (16 refused 1e7-point goals held 1.7 GB).
            goal_handle.request.fc_hz, goal_handle.request.mu = [], []
            with self._lock:
                following = self._waiting.popleft() if self._waiting else None
                self._active = following
            if following is not None and not self._stopping.is_set():
                following.execute()


class SweepRunner:
    """
    Run one sweep goal on the settings in force: feedback, cancel, the result published.

    Parameters
    ----------
    node : rclpy.node.Node
        The node (its context and clock).
    settings : callable
        The `NodeSettings` in force, read once at the goal's start.
    publish : callable
        Records and publishes a finished sweep's `SweepResult`.
    stopping : threading.Event
        Set when the node stops: a running sweep then ends at its next progress report.

    """

    def __init__(self, node, settings: Callable[[], object],
                 publish: Callable[[SweepResult], None], stopping: threading.Event) -> None:
        self._node = node
        self._settings = settings
        self._publish = publish
        self._stopping = stopping

    def __call__(self, goal_handle) -> Sweep.Result:
        """The goal's result; the goal handle ends succeeded, aborted or cancelled."""
        settings = self._settings()
        goal = goal_handle.request
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
            return Sweep.Result(success=False, message='sweep cancelled before it started')
        try:
            call = goal_to_sweep(goal, settings)
            grid = call.run(settings.model, settings.psd, self._progress(goal_handle))
        except SweepCancelled as exc:
            if goal_handle.is_cancel_requested:
                self._unless_shut_down(goal_handle.canceled)
                return Sweep.Result(success=False, message=str(exc))
            self._unless_shut_down(goal_handle.abort)
            return Sweep.Result(success=False, message=f'{exc}: the node is shutting down')
        except RandvibError as exc:
            goal_handle.abort()
            return Sweep.Result(success=False, message=str(exc))
        result = sweep_result_from_grid(grid, goal, call, settings.model.source,
                                        stamp=self._node.get_clock().now().to_msg())
        self._publish(result)
        goal_handle.succeed()
        return Sweep.Result(success=True, message='', result=result)

    def _progress(self, goal_handle) -> Callable[[int, int], bool]:
        """The sweep's progress callback: feedback at most every `FEEDBACK_PERIOD_S`."""
        last_sent = [-1.0]

        def progress(done: int, total: int) -> bool:
            if self._stopping.is_set() or not self._node.context.ok():
                return False
            now = time.monotonic()
            if done == total or now - last_sent[0] >= FEEDBACK_PERIOD_S:
                last_sent[0] = now
                self._unless_shut_down(goal_handle.publish_feedback, Sweep.Feedback(
                    fraction_done=done / total, points_done=done, points_total=total))
            return not goal_handle.is_cancel_requested

        return progress

    def _unless_shut_down(self, call, *args) -> None:
        """
        Publish through the action server; once the context is shut down, skip quietly.

        rcl's error (RCLError, not exported by rclpy) is a RuntimeError.
        """
        try:
            call(*args)
        except RuntimeError:
            if self._node.context.ok():
                raise
