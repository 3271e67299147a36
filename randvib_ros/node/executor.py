"""
The node's executor: latency-critical callbacks in the spinning thread, the rest on a pool.

rclpy's `MultiThreadedExecutor` hands every callback to a worker thread and meanwhile
rebuilds its wait set in Python, holding the GIL the callback needs: on two cores that cost
each evaluation about 0.2 ms of CPU, and a trivial service's round trip took 0.83 ms instead
of 0.45 ms. `ServingExecutor` runs the callbacks of the groups it is given (the evaluate
service's) where it waits, as a `SingleThreadedExecutor` would, and every other callback (a
sweep, its cancel requests, parameter services) on a thread pool, so evaluations are still
answered while a sweep runs.

It implements `Executor`'s public methods (`spin_once`, `spin_once_until_future_complete`,
`spin_until_future_complete`) on `wait_for_ready_callbacks`, as rclpy's documentation asks of
a custom executor, and overrides none of its private ones.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
import time

from rclpy.callback_groups import CallbackGroup
from rclpy.executors import (
    ConditionReachedException,
    Executor,
    ExternalShutdownException,
    ShutdownException,
    TimeoutException,
    TimeoutObject,
)


class ServingExecutor(Executor):
    """
    Run the callbacks of `inline_groups` in the spinning thread, the others on `num_threads`.

    Callbacks of one group still run one at a time, as the group says. `after_inline` runs
    after each inline callback, once its response is sent (the log writing of the nodes).
    """

    def __init__(self, inline_groups: Iterable[CallbackGroup], num_threads: int, *,
                 after_inline: Callable[[], None] | None = None, context=None) -> None:
        super().__init__(context=context)
        self._inline = tuple(inline_groups)
        self._after_inline = after_inline
        self._pool = ThreadPoolExecutor(num_threads, thread_name_prefix='randvib_worker')
        self._running: list = []
        self._stopped = False

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Wait for one ready callback (up to `timeout_sec` [s]) and run or dispatch it."""
        self._run_one(timeout_sec)

    def spin_once_until_future_complete(self, future, timeout_sec: float | None = None
                                        ) -> None:
        """`spin_once`, returning early when `future` completes."""
        future.add_done_callback(lambda _: self.wake())
        self._run_one(timeout_sec, future.done)

    def spin_until_future_complete(self, future, timeout_sec: float | None = None) -> None:
        """Run callbacks until `future` completes, the executor stops or `timeout_sec` [s]."""
        future.add_done_callback(lambda _: self.wake())
        end = None if timeout_sec is None or timeout_sec < 0 else time.monotonic() + timeout_sec
        # One TimeoutObject throughout, as rclpy's own loop does: the same arguments let
        # `wait_for_ready_callbacks` go on with its wait set instead of building a new one.
        left = None if end is None else TimeoutObject(timeout_sec)
        while self.context.ok() and not self._stopped and not future.done():
            self._run_one(left, future.done)
            if end is not None:
                if time.monotonic() >= end:
                    return
                left.timeout = end - time.monotonic()

    def _run_one(self, timeout_sec: float | TimeoutObject | None,
                 condition: Callable[[], bool] = lambda: False) -> None:
        """Take one ready callback (`wait_for_ready_callbacks`, rclpy's public way) and run it."""
        try:
            handler, entity, _node = self.wait_for_ready_callbacks(
                timeout_sec, None, condition)
        except (ShutdownException, ExternalShutdownException, TimeoutException,
                ConditionReachedException):
            return
        group = getattr(entity, 'callback_group', None)
        if any(group is inline for inline in self._inline):
            handler()                                          # the response is sent
            if self._after_inline is not None:
                self._after_inline()
            handler.result()                                   # raise what it raised
        else:
            self._pool.submit(handler)
            self._running.append(handler)
        for task in [task for task in self._running if task.done()]:
            self._running.remove(task)
            task.result()

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        """Stop, wait for the running callbacks (up to `timeout_sec` [s]) and the pool."""
        self._stopped = True
        success = super().shutdown(timeout_sec)
        self._pool.shutdown(wait=True)
        return success
