"""
Replay timing: hand a log's messages to a publisher at their original pace, scaled by a rate.

No ROS here: `replay` calls `publish(message)` for each `LoggedMessage` when it is due; the
node layer's publisher puts the CDR bytes on the wire.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
import time

from randvib_ros.recording.reader import LoggedMessage


def replay(messages: Iterable[LoggedMessage], publish: Callable[[LoggedMessage], None],
           rate: float = 1.0, clock=time.monotonic, sleep=time.sleep,
           should_stop: Callable[[], bool] = lambda: False) -> int:
    """
    Publish `messages` (in log-time order) with their original spacing divided by `rate`.

    The first message goes out at once; message k at (t_k - t_0) / rate [s] after it, where
    t are the log times. `rate` <= 0 publishes back to back. Stops early when
    `should_stop()` turns true (checked at least every 0.1 s). Returns the number published.
    """
    start_wall = None
    start_log = 0
    count = 0
    for message in messages:
        if start_wall is None:
            start_wall, start_log = clock(), message.log_time_ns
        elif rate > 0:
            due = start_wall + (message.log_time_ns - start_log) * 1e-9 / rate
            while True:
                if should_stop():
                    return count
                wait = due - clock()
                if wait <= 0:
                    break
                sleep(min(wait, 0.1))
        if should_stop():
            return count
        publish(message)
        count += 1
    return count
