"""
Client tools behind `randvib ros call|sweep|echo`: a short-lived node per command.

Each tool runs in its own rclpy context without rclpy's signal handlers, so Ctrl-C arrives
as KeyboardInterrupt: `sweep` then cancels its goal on the node before it exits.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import sys
import time

from randvib_interfaces.action import Sweep
from randvib_interfaces.msg import ModelInfo, SweepResult
from randvib_interfaces.srv import EvaluateComponent
import rclpy
from rclpy.action import ActionClient
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
import yaml

from randvib_ros.cli import EXIT_BAD_INPUT, parse_float_list
from randvib_ros.core.errors import InputError
from randvib_ros.node.commands import EXIT_FAILED, EXIT_INTERRUPTED
from randvib_ros.node.convert import float_array, grid_from_sweep_result, message_to_dict
from randvib_ros.node.server import latched_qos

TOPIC_TYPES = {'sweep_results': SweepResult, 'model_info': ModelInfo}
"""Topics `echo` knows, by the last part of their name."""

ARRAY_FIELDS = ('frequency_hz', 'interface_psd', 'component_psd')
"""Response fields `call --no-arrays` leaves out."""

RETRY_S = 2.0
"""Seconds without an answer after which an evaluate request is sent again [s]."""

SERVER_GONE_S = 3.0
"""Seconds a running sweep's action server may be missing from the graph before `sweep`
gives up on it [s] (the node stopped or crashed)."""

_counter = itertools.count()


class ToolError(Exception):
    """A ROS-side failure of a tool (no server, timeout): one line, exit status 1."""


def resolve_name(target: str, name: str) -> str:
    """The absolute name of `name` under the node `target` ('/ns/randvib' + '/sweep')."""
    return '/' + '/'.join(part for part in (target.strip('/'), name.strip('/')) if part)


@contextlib.contextmanager
def client_node(kind: str):
    """A node in a fresh context with a single-threaded executor, torn down on exit."""
    context = Context()
    rclpy.init(args=['randvib'], context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    node = Node(f'randvib_{kind}_{os.getpid()}_{next(_counter)}', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def dump(data: dict, as_json: bool) -> str:
    """One message as YAML (block style, lists of numbers inline) or one JSON line."""
    if as_json:
        return json.dumps(data)
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=99).rstrip()


def call_with_retry(executor, client, request, timeout_s: float, retry_s: float = RETRY_S):
    """
    Call an idempotent service; send the request again when no answer comes in `retry_s` [s].

    A server drops its response when it has not yet discovered the client's response reader
    (rmw_fastrtps waits 100 ms, then logs 'client will not receive response'), which a fresh
    client on a loaded machine runs into although `wait_for_service` succeeded. Raises
    `ToolError` after `timeout_s` [s] without an answer.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        future = client.call_async(request)
        executor.spin_until_future_complete(
            future, timeout_sec=max(0.0, min(retry_s, deadline - time.monotonic())))
        if future.done():
            return future.result()
        client.remove_pending_request(future)
        if time.monotonic() >= deadline:
            raise ToolError(f'service {client.srv_name}: no answer after {timeout_s:g} s')


def _wait(executor, future, timeout_s: float | None, what: str):
    executor.spin_until_future_complete(future, timeout_sec=timeout_s)
    if not future.done():
        raise ToolError(f'{what}: no answer after {timeout_s:g} s')
    return future.result()


def _fail(exc: ToolError) -> int:
    print(f'randvib: error: {exc}', file=sys.stderr)
    return EXIT_FAILED


# --- call --------------------------------------------------------------------------------------

def call_evaluate(target: str, request: EvaluateComponent.Request, timeout_s: float = 10.0
                  ) -> EvaluateComponent.Response:
    """Call `<target>/evaluate_component` once and return the response."""
    name = resolve_name(target, 'evaluate_component')
    with client_node('call') as (node, executor):
        client = node.create_client(EvaluateComponent, name)
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise ToolError(f'service {name} not available after {timeout_s:g} s')
        return call_with_retry(executor, client, request, timeout_s)


def run_call(args) -> int:
    """`randvib ros call`: print the response; exit 2 if the node refused the request."""
    request = EvaluateComponent.Request(
        component_mass=args.mass, mass_ratio=args.mu, hard_mounted_frequency=args.fc,
        node_id=args.node, direction=args.direction, excitation_direction=args.excitation,
        damping_ratio=args.damping, modes=args.modes, method=args.method)
    try:
        with interruptible():
            response = call_evaluate(args.target, request, args.timeout)
    except ToolError as exc:
        return _fail(exc)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    data = message_to_dict(response)
    if args.no_arrays:
        for field in ARRAY_FIELDS:
            data.pop(field)
    print(dump(data, args.json))
    if not response.success:
        print(f'randvib: error: {response.message}', file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


# --- sweep -------------------------------------------------------------------------------------

class ProgressBar:
    """Sweep progress on stderr: a bar redrawn in place on a terminal, else a line per 10 %."""

    WIDTH = 40

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty()
        self._last_tenth = -1

    def update(self, done: int, total: int) -> None:
        """Show `done` of `total` points."""
        fraction = done / total if total else 0.0
        if self.tty:
            filled = int(round(self.WIDTH * fraction))
            self.stream.write(f'\rsweep [{"#" * filled}{"." * (self.WIDTH - filled)}] '
                              f'{100 * fraction:5.1f} % {done}/{total}')
            self.stream.flush()
            return
        tenth = int(10 * fraction)
        if tenth > self._last_tenth:
            self._last_tenth = tenth
            print(f'sweep: {100 * fraction:.0f} % ({done}/{total} points)', file=self.stream,
                  flush=True)

    def close(self) -> None:
        """End the bar's line."""
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()


def run_sweep_goal(target: str, goal: Sweep.Goal, timeout_s: float = 10.0, feedback=None):
    """
    Send a sweep goal to `<target>/sweep` and wait for its result.

    `feedback(msg)` gets each Sweep.Feedback. On KeyboardInterrupt the goal is cancelled on
    the node and the interrupt re-raised once the node has answered. Returns the action's
    GetResult response (`status`, `result`).
    """
    name = resolve_name(target, 'sweep')
    with client_node('sweep') as (node, executor):
        client = ActionClient(node, Sweep, name)
        try:
            if not client.wait_for_server(timeout_sec=timeout_s):
                raise ToolError(f'action {name} not available after {timeout_s:g} s')
            sent = client.send_goal_async(
                goal, feedback_callback=None if feedback is None
                else (lambda message: feedback(message.feedback)))
            handle = _wait(executor, sent, timeout_s, f'action {name}')
            if not handle.accepted:
                raise ToolError(f'action {name} rejected the goal (the node is stopping)')
            result = handle.get_result_async()
            try:
                _wait_for_result(executor, client, result, name)
            except KeyboardInterrupt:
                _wait(executor, handle.cancel_goal_async(), timeout_s, f'cancel on {name}')
                _wait(executor, result, timeout_s, f'action {name}')
                raise
            return result.result()
        finally:
            client.destroy()


def _wait_for_result(executor, client, result, name: str) -> None:
    """Spin until `result` is done; `ToolError` once the server is gone for `SERVER_GONE_S`."""
    last_seen = time.monotonic()
    while not result.done():
        executor.spin_once(timeout_sec=0.1)          # short waits keep Ctrl-C responsive
        if client.server_is_ready():
            last_seen = time.monotonic()
        elif time.monotonic() - last_seen > SERVER_GONE_S:
            raise ToolError(f'action {name} went away before the sweep ended')


@contextlib.contextmanager
def interruptible():
    """
    Make Ctrl-C raise KeyboardInterrupt inside the block, on which the tools clean up.

    Also when SIGINT was ignored as Python started (a background job of a shell without job
    control), which Python then leaves ignored.
    """
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_sweep(args) -> int:
    """`randvib ros sweep`: run the action with a progress bar, print the sweep result."""
    goal = Sweep.Goal(
        node_id=args.node, direction=args.direction, excitation_direction=args.excitation,
        fc_hz=float_array(parse_float_list(args.fc, 'fc')),
        mu=float_array(parse_float_list(args.mu, 'mu', log_range=False)),
        damping_ratio=args.damping, modes=args.modes, method=args.method)
    bar = ProgressBar()
    try:
        with interruptible():
            answer = run_sweep_goal(args.target, goal, args.timeout,
                                    lambda fb: bar.update(fb.points_done, fb.points_total))
    except ToolError as exc:
        bar.close()
        return _fail(exc)
    except KeyboardInterrupt:
        bar.close()
        print('randvib: sweep cancelled', file=sys.stderr)
        return EXIT_INTERRUPTED
    bar.close()
    result = answer.result
    if not result.success:
        print(f'randvib: error: {result.message}', file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.plot:
        from randvib_ros.io import plots

        plots.plot_sweep(grid_from_sweep_result(result.result),
                         f'{args.target}: node {args.node} {args.direction} '
                         f'({result.result.method} method)', args.plot)
    print(dump(message_to_dict(result.result), args.json))
    return 0


# --- echo --------------------------------------------------------------------------------------

def topic_type(topic: str):
    """The message type of a topic named ..../sweep_results or ..../model_info."""
    last = topic.rstrip('/').rsplit('/', 1)[-1]
    if last not in TOPIC_TYPES:
        raise InputError(f'topic must end in {" or ".join(TOPIC_TYPES)}, got {topic!r}')
    return TOPIC_TYPES[last]


def echo(topic: str, on_message, once: bool = False, timeout_s: float | None = None) -> int:
    """
    Subscribe (transient-local) to `topic` and hand each message to `on_message`.

    Returns the number of messages received: with `once`, after the first one or after
    `timeout_s` [s]; otherwise when interrupted.
    """
    count = 0

    def receive(message):
        nonlocal count
        count += 1
        on_message(message)

    with client_node('echo') as (node, executor):
        node.create_subscription(topic_type(topic), topic, receive, latched_qos())
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not (once and count):
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                break
            executor.spin_once(timeout_sec=0.1 if remaining is None else min(0.1, remaining))
    return count


def run_echo(args) -> int:
    """`randvib ros echo`: print each message as a YAML document (or a JSON line)."""
    topic = args.topic if args.topic.startswith('/') else resolve_name(args.target, args.topic)

    def show(message):
        text = dump(message_to_dict(message), args.json)
        print(text if args.json else f'{text}\n---', flush=True)

    try:
        with interruptible():
            count = echo(topic, show, once=args.once,
                         timeout_s=args.timeout if args.once else None)
    except KeyboardInterrupt:
        return 0
    if args.once and not count:
        return _fail(ToolError(f'no message on {topic} after {args.timeout:g} s'))
    return 0
