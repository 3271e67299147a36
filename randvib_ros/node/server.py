"""
The `randvib` node: the evaluate service, the sweep action and the latched result topics.

Run it with the `randvib_node` entry point or ``python -m randvib_ros.node.server``, with
``--ros-args`` as for any ROS node (``-r __ns:=/truss_a``, ``-p psd:=gevs-qual``,
``--params-file config/randvib.yaml``).

Names (under the node's namespace and name, `/randvib/` by default):

- service ``~/evaluate_component`` (randvib_interfaces/srv/EvaluateComponent);
- action ``~/sweep`` (randvib_interfaces/action/Sweep): feedback = fraction done, cancel
  honoured between chunks of the sweep, one sweep at a time (later goals wait their turn);
- topics ``~/sweep_results`` (randvib_interfaces/msg/SweepResult, every finished sweep) and
  ``~/model_info`` (randvib_interfaces/msg/ModelInfo), both transient-local, depth 1.

With the `log_path` parameter set, the node records to an MCAP log (rosbag2 layout, see
`randvib_ros.node.recorder`): every evaluate request and response as service events on
``~/evaluate_component/_service_event``, every sweep result, the model info, and a metadata
record of the package version, model and parameters in force; `log_max_size` and
`log_max_duration` split it into numbered files. `log_flush` says when the log reaches the
operating system: 'chunk' (a chunk of up to 1 MiB or 1 s at a time, after the responses go
out), 'message' (each evaluate call, sweep result and model info as a chunk of its own,
written before the response is sent or the result published, so that a SIGKILL loses
nothing answered) or 'fsync' ('message', forced to the disk: a power loss loses nothing
answered). Setting `log_path` at run time closes the current log and opens the new one
('' stops recording); `log_flush` applies to the next messages of the same log. With
`service_introspection` set to 'contents', rcl also publishes those service events on that
topic, for an outside recorder (`randvib bag record`, `ros2 bag record --services`).

The node runs on a `ServingExecutor` (`node_executor`): evaluations in the spinning thread,
one at a time in arrival order (they hold the GIL: concurrent ones would only slow each
other), from a request queue of `REQUEST_QUEUE_DEPTH`; the sweep, its cancel requests and
the parameter services on worker threads, so evaluations are answered while a sweep runs.
"""

from __future__ import annotations

import collections
import dataclasses
import os
import sys
import threading
import time
import warnings

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from randvib_interfaces.action import Sweep
from randvib_interfaces.msg import ModelInfo, SweepResult
from randvib_interfaces.srv import EvaluateComponent
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.service_introspection import ServiceIntrospectionState

from randvib_ros import __version__
from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.errors import InputError, RandvibError, show
from randvib_ros.core.sweep import SweepCancelled, sweep_component
from randvib_ros.core.warm_up import warm_up
from randvib_ros.core.warning import RandvibWarning
from randvib_ros.node.convert import (
    goal_to_kwargs,
    model_info_from_model,
    request_to_kwargs,
    response_from_error,
    response_from_load,
    sweep_result_from_grid,
)
from randvib_ros.node.executor import ServingExecutor
from randvib_ros.node.recorder import (
    NodeRecorder,
    RecordingConfig,
    make_topic,
    ros_type_name,
    service_event_topic,
)
from randvib_ros.node.settings import (
    PARAMETERS,
    NodeSettings,
    ParameterSpec,
    converted_value,
    settings_from_parameters,
)
from randvib_ros.recording.layout import metadata_record

NODE_NAME = 'randvib'
"""Default node name: the node's names resolve under /randvib/ (or /<namespace>/randvib/)."""

FEEDBACK_PERIOD_S = 0.05
"""Shortest interval between two sweep feedback messages [s] (first and last always sent)."""

REQUEST_QUEUE_DEPTH = 256
"""Evaluate requests the service holds while it computes. ROS's default of 10 silently drops
the oldest requests, which then never get an answer, as soon as more than 10 clients wait."""

MAX_WAITING_GOALS = 256
"""Sweep goals the node holds behind the running one; a goal beyond them is aborted at once
with the reason (an action can only reject a goal without one)."""

SHUTDOWN_POLL_S = 0.2
"""How often the node checks that its context is still valid [s] (see `_wake_on_shutdown`)."""

EXIT_BAD_PARAMETERS = 2

EXIT_MIDDLEWARE = 1
"""Exit status when rcl/the RMW refuses to start (context or node creation), e.g. security
enabled with these Fast DDS wheels, which lack the DDS-Security plugins."""


def _one_line(exc: Exception) -> str:
    """An rcl error's text on one line (rcl joins its parts with newlines)."""
    return ' '.join(str(exc).split())


def latched_qos() -> QoSProfile:
    """Transient-local, reliable, depth 1: a late subscriber gets the last message."""
    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def service_qos() -> QoSProfile:
    """The evaluate service's QoS: reliable, with room for `REQUEST_QUEUE_DEPTH` requests."""
    return QoSProfile(depth=REQUEST_QUEUE_DEPTH, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def action_server_qos() -> dict[str, QoSProfile]:
    """
    The sweep action's goal, result and cancel services: `service_qos()` each.

    ROS's default depth of 10 dropped goals when 100 arrived at once: they were never
    answered. The feedback and status topics keep rclpy's defaults.
    """
    return {f'{service}_service_qos_profile': service_qos()
            for service in ('goal', 'result', 'cancel')}


def _descriptor(spec) -> ParameterDescriptor:
    kind = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
            str: ParameterType.PARAMETER_STRING}[type(spec.default)]
    descriptor = ParameterDescriptor(
        name=spec.name, type=kind, description=spec.description,
        additional_constraints=spec.constraints, read_only=spec.read_only)
    if spec.range is not None and kind == ParameterType.PARAMETER_DOUBLE:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=spec.range[0], to_value=spec.range[1], step=0.0)]
    elif spec.range is not None:
        descriptor.integer_range = [
            IntegerRange(from_value=spec.range[0], to_value=spec.range[1], step=1)]
    return descriptor


def _parameter_key(parameters) -> tuple:
    """What identifies one set_parameters change: its names and values."""
    return tuple((p.name, repr(p.value)) for p in parameters)


class RandvibNode(Node):
    """
    Random-vibration loads of components on one secondary structure, over ROS 2.

    Raises `RandvibError` at construction when the parameters it starts with are invalid
    (`InputError` when rclpy refuses one against its descriptor), having released what it
    created.
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        # Before Node.__init__: rclpy destroys the nodes of a context at its shutdown, so
        # `destroy_node` may run on a node whose construction failed.
        self._stopping = threading.Event()
        self._recorder = None
        self._validated = (None, None)          # the change on_set_parameters accepted last
        self._sweep_server = None
        super().__init__(node_name, **kwargs)
        try:
            self._set_up()
        except BaseException:
            self.destroy_node()
            raise
        self.get_logger().info(
            f'model {self._settings.model.source} ({self._settings.model.mode_count} modes, '
            f'{self._settings.model.total_mass:.2f} kg), psd {self._settings.psd_spec}')

    def _set_up(self) -> None:
        for spec in PARAMETERS:
            self._declare(spec)
        self._settings = settings_from_parameters(self._parameter_values())
        warm_up()                               # the first request is answered at full speed
        self.add_pre_set_parameters_callback(self.before_set_parameters)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.add_post_set_parameters_callback(self.on_parameters_set)

        self._sweep_lock = threading.Lock()
        self._active_goal = None
        self._waiting_goals: collections.deque = collections.deque()
        self._overflow_goals: set[int] = set()

        self._model_info_pub = self.create_publisher(ModelInfo, '~/model_info', latched_qos())
        self._sweep_pub = self.create_publisher(SweepResult, '~/sweep_results', latched_qos())
        self.evaluate_group = MutuallyExclusiveCallbackGroup()   # run inline by the executor
        self._evaluate_srv = self.create_service(
            EvaluateComponent, '~/evaluate_component', self.on_evaluate,
            qos_profile=service_qos(), callback_group=self.evaluate_group)
        self._model_info = None
        # Transient-local, so that a monitor started later still gets the last status; a
        # volatile subscriber (rqt_robot_monitor, diagnostic_aggregator) matches it too.
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                      latched_qos())
        self._recorder = NodeRecorder(
            self._report_recording_fault, EvaluateComponent,
            service_event_topic(self._evaluate_srv.service_name))
        self._apply_recording(None)
        self._apply_introspection()
        self._sweep_server = ActionServer(
            self, Sweep, '~/sweep', execute_callback=self.execute_sweep,
            goal_callback=self.on_goal, handle_accepted_callback=self.on_goal_accepted,
            cancel_callback=self.on_cancel, callback_group=MutuallyExclusiveCallbackGroup(),
            **action_server_qos())
        self.publish_model_info()

    @property
    def settings(self) -> NodeSettings:
        """The parameters in force (each request reads them once, at its start)."""
        return self._settings

    def _parameter_values(self) -> dict:
        return {spec.name: self.get_parameter(spec.name).value for spec in PARAMETERS}

    # --- parameters -------------------------------------------------------------------------

    def _declare(self, spec: ParameterSpec) -> None:
        """
        Declare one parameter with its descriptor, from the value given at start-up if any.

        rclpy checks a value given with ``-p`` or ``--params-file`` against the descriptor and
        raises for another type or a number out of range. Then the value is read as given,
        without a type, and declared again converted (`converted_value`: an integer for a
        double or a string parameter, ``log_max_duration:=600``), or refused in one line.
        """
        descriptor = _descriptor(spec)
        try:
            self.declare_parameter(spec.name, spec.default, descriptor)
            return
        except (InvalidParameterTypeException, InvalidParameterValueException):
            pass
        given = self.declare_parameter(spec.name, spec.default,
                                       ParameterDescriptor(dynamic_typing=True)).value
        self.undeclare_parameter(spec.name)
        value = converted_value(spec, given)
        if value is not None:
            try:
                self.declare_parameter(spec.name, value, descriptor, ignore_override=True)
                return
            except InvalidParameterValueException:      # out of the descriptor's range
                pass
        raise InputError(f'{spec.name} must be {spec.rule}, got {show(given)}')

    def before_set_parameters(self, parameters: list[Parameter]) -> list[Parameter]:
        """Give an integer set at run time the parameter's type, as at start-up (`_declare`)."""
        specs = {spec.name: spec for spec in PARAMETERS}
        converted = []
        for parameter in parameters:
            spec = specs.get(parameter.name)
            value = None if spec is None else converted_value(spec, parameter.value)
            converted.append(parameter if value is None or value is parameter.value
                             else Parameter(parameter.name, value=value))
        return converted

    def on_set_parameters(self, parameters) -> SetParametersResult:
        """
        Refuse a change that makes the parameters invalid, with the reason.

        A run-time change is validated as one (`settings_from_parameters` with the settings in
        force): new model, PSD and log files must lie inside data_dir and log_dir. The
        settings validated here are the ones `on_parameters_set` puts in force.
        """
        values = self._parameter_values()
        # rclpy lets a caller create a parameter with an empty name: only the node's own
        # parameters (and rclpy's use_sim_time) can be set.
        known = {*values, 'use_sim_time'}
        unknown = [p.name for p in parameters if p.name not in known]
        if unknown:
            return SetParametersResult(successful=False, reason=(
                f"parameter name must be one of the node's parameters ({', '.join(values)}), "
                f'got {show(unknown[0])}'))
        values.update({p.name: p.value for p in parameters})
        try:
            settings = settings_from_parameters(values, self._settings,
                                                changed={p.name for p in parameters})
        except RandvibError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._validated = (_parameter_key(parameters), settings)
        return SetParametersResult(successful=True)

    def on_parameters_set(self, parameters) -> None:
        """Put accepted parameters in force for later requests; republish a new model."""
        previous = self._settings
        key, settings = self._validated
        self._validated = (None, None)
        self._settings = settings if key == _parameter_key(parameters) else (
            settings_from_parameters(self._parameter_values(), previous,
                                     changed={p.name for p in parameters}))
        if self._settings.model is not previous.model:
            self.publish_model_info()
            self.get_logger().info(f'model {self._settings.model.source} loaded')
        self._apply_recording(previous)
        if self._settings.service_introspection != previous.service_introspection:
            self._apply_introspection()

    def publish_model_info(self) -> None:
        """Publish the loaded model on ~/model_info (latched), and record it."""
        self._model_info = model_info_from_model(self._settings.model)
        if self._recorder is not None:             # logged first: see `log_flush`
            self._recorder.message(self._model_info_pub.topic_name, self._model_info)
        self._model_info_pub.publish(self._model_info)

    # --- recording --------------------------------------------------------------------------

    @property
    def recorder(self) -> NodeRecorder:
        """The MCAP recorder (its `files`, `failed` and `config`)."""
        return self._recorder

    @staticmethod
    def _recording_config(settings: NodeSettings | None) -> RecordingConfig | None:
        if settings is None or not settings.log_path:
            return None
        return RecordingConfig(settings.log_path, settings.log_max_size,
                               settings.log_max_duration, settings.log_flush)

    def _metadata(self) -> dict[str, str]:
        model_info = self._model_info or model_info_from_model(self._settings.model)
        return metadata_record(__version__, self.get_fully_qualified_name(),
                               self._settings.model.source, model_info.model_hash,
                               self._settings.values(), time.time_ns())

    def _apply_recording(self, previous: NodeSettings | None) -> None:
        """Open, change or close the log at start and after a parameter change."""
        config = self._recording_config(self._settings)
        before = self._recording_config(previous)
        if config is not None and before is not None and \
                dataclasses.replace(config, flush=before.flush) == before:
            self._recorder.set_flush(config.flush)             # the same log goes on
            self._recorder.metadata(self._metadata())          # the parameters now in force
            return
        if config is None:
            if before is not None:
                self._recorder.stop()
                self.get_logger().info(f'recording to {before.path} stopped')
                self._publish_recording_status(DiagnosticStatus.OK,
                                               f'recording to {before.path} stopped')
            return
        initial = []
        if self._model_info is not None:
            initial.append((self._model_info_pub.topic_name, self._model_info, time.time_ns()))
        self._recorder.start(config, self._log_topics(), initial=initial,
                             metadata=self._metadata())
        if self._recorder.active:
            self.get_logger().info(f'recording to {config.path}')
            self._publish_recording_status(DiagnosticStatus.OK, f'recording to {config.path}')

    def _report_recording_fault(self, text: str) -> None:
        """A recording fault: on the node's log and as an ERROR on /diagnostics."""
        self.get_logger().error(text)
        self._publish_recording_status(DiagnosticStatus.ERROR, text)

    def _publish_recording_status(self, level: bytes, text: str) -> None:
        """
        The recording's state as diagnostic_msgs/DiagnosticArray on /diagnostics.

        Published on every change, transient-local: a monitor started later still gets the
        last one (a fault at start-up, say), so no periodic republishing is needed and an
        idle node has no timer to wake it.
        """
        config = self._recorder.config
        status = DiagnosticStatus(
            level=level, name=f'{self.get_name()}: recording', message=text,
            hardware_id=self.get_fully_qualified_name(),
            values=[KeyValue(key='log_path', value=str(config.path) if config else '')])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        try:
            self._diagnostics_pub.publish(array)
        except _rclpy.RCLError:
            pass                        # shutting down: the log line is all that can go out

    def _apply_introspection(self) -> None:
        """Publish (or not) the evaluate service's events, as `service_introspection` says."""
        state = {'off': ServiceIntrospectionState.OFF,
                 'metadata': ServiceIntrospectionState.METADATA,
                 'contents': ServiceIntrospectionState.CONTENTS}[
                     self._settings.service_introspection]
        self._evaluate_srv.configure_introspection(self.get_clock(), service_qos(), state)

    def _log_topics(self) -> list:
        return [
            make_topic(self._model_info_pub.topic_name, ros_type_name(ModelInfo),
                       transient_local=True, depth=1),
            make_topic(self._sweep_pub.topic_name, ros_type_name(SweepResult),
                       transient_local=True, depth=1),
            make_topic(self._recorder.event_topic, ros_type_name(EvaluateComponent.Event),
                       depth=REQUEST_QUEUE_DEPTH),
        ]

    # --- the evaluate service ---------------------------------------------------------------

    def write_log(self) -> None:
        """Write the log's waiting messages now (the executor calls it between requests)."""
        self._recorder.drain()

    def on_evaluate(self, request: EvaluateComponent.Request,
                    response: EvaluateComponent.Response) -> EvaluateComponent.Response:
        """One component: sigma [g], the PSDs [g^2/Hz]; a refused request gets the reason."""
        received_ns = time.time_ns()
        settings = self._settings
        try:
            load = evaluate_component(settings.model, settings.psd,
                                      placements=settings.placements,
                                      **request_to_kwargs(request, settings))
        except RandvibError as exc:
            response = response_from_error(str(exc))
        else:
            response = response_from_load(load, response)
        self._recorder.evaluation(request, response, received_ns, time.time_ns())
        return response

    # --- the sweep action -------------------------------------------------------------------

    def on_goal(self, goal: Sweep.Goal) -> GoalResponse:
        """Accept goals until the node stops: a bad one ends aborted with the reason."""
        return GoalResponse.REJECT if self._stopping.is_set() else GoalResponse.ACCEPT

    def on_cancel(self, goal_handle) -> CancelResponse:
        """Accept every cancel request; the sweep stops at its next progress report."""
        return CancelResponse.ACCEPT

    def on_goal_accepted(self, goal_handle) -> None:
        """
        Start the goal now, or after the sweeps already accepted (one runs at a time).

        A goal beyond `MAX_WAITING_GOALS` waiting ones starts too, to be aborted at once.
        """
        with self._sweep_lock:
            start = self._active_goal is None
            if start:
                self._active_goal = goal_handle
            elif len(self._waiting_goals) < MAX_WAITING_GOALS:
                self._waiting_goals.append(goal_handle)
            else:
                self._overflow_goals.add(id(goal_handle))
                start = True
        if start:
            goal_handle.execute()

    def execute_sweep(self, goal_handle) -> Sweep.Result:
        """Run one sweep goal, then start the next waiting one."""
        with self._sweep_lock:
            overflow = id(goal_handle) in self._overflow_goals
            self._overflow_goals.discard(id(goal_handle))
        if overflow:
            goal_handle.abort()
            return Sweep.Result(success=False, message=(
                f'sweep queue full: {MAX_WAITING_GOALS} goals wait already; send it later'))
        try:
            return self._run_sweep(goal_handle)
        finally:
            # rclpy keeps the goal handle, and with it the request, for the action's
            # result_timeout (10 s): its arrays go now (16 refused 1e7-point goals held 1.7 GB).
            goal_handle.request.fc_hz, goal_handle.request.mu = [], []
            with self._sweep_lock:
                following = self._waiting_goals.popleft() if self._waiting_goals else None
                self._active_goal = following
            if following is not None and not self._stopping.is_set():
                following.execute()

    def _run_sweep(self, goal_handle) -> Sweep.Result:
        settings = self._settings
        goal = goal_handle.request
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
            return Sweep.Result(success=False, message='sweep cancelled before it started')
        last_sent = [-1.0]

        def progress(done: int, total: int) -> bool:
            if self._stopping.is_set() or not self.context.ok():
                return False
            now = time.monotonic()
            if done == total or now - last_sent[0] >= FEEDBACK_PERIOD_S:
                last_sent[0] = now
                self._unless_shut_down(goal_handle.publish_feedback, Sweep.Feedback(
                    fraction_done=done / total, points_done=done, points_total=total))
            return not goal_handle.is_cancel_requested

        try:
            kwargs = goal_to_kwargs(goal, settings)
            grid = sweep_component(settings.model, settings.psd, progress=progress, **kwargs)
        except SweepCancelled as exc:
            if goal_handle.is_cancel_requested:
                self._unless_shut_down(goal_handle.canceled)
                return Sweep.Result(success=False, message=str(exc))
            self._unless_shut_down(goal_handle.abort)
            return Sweep.Result(success=False, message=f'{exc}: the node is shutting down')
        except RandvibError as exc:
            goal_handle.abort()
            return Sweep.Result(success=False, message=str(exc))
        result = sweep_result_from_grid(grid, goal, kwargs, settings.model.source,
                                        stamp=self.get_clock().now().to_msg())
        self._recorder.message(self._sweep_pub.topic_name, result)   # first: `log_flush`
        self._sweep_pub.publish(result)
        goal_handle.succeed()
        return Sweep.Result(success=True, message='', result=result)

    def _unless_shut_down(self, call, *args) -> None:
        """Publish through the action server; once the context is shut down, skip quietly."""
        try:
            call(*args)
        except _rclpy.RCLError:
            if self.context.ok():
                raise

    # --- life cycle -------------------------------------------------------------------------

    def stop(self) -> None:
        """Refuse new goals and make a running sweep stop at its next progress report."""
        self._stopping.set()

    def destroy_node(self) -> None:
        """Stop sweeps, close the log (summary and index), then release the ROS entities."""
        self.stop()
        if self._recorder is not None:
            self._recorder.stop()
        if self._sweep_server is not None:
            self._sweep_server.destroy()
        super().destroy_node()


def executor_threads() -> int:
    """Worker threads of the node's executor: a sweep, its cancels, parameter services."""
    return max(4, len(os.sched_getaffinity(0)) + 2)


def node_executor(*nodes: RandvibNode, inline_groups=()) -> ServingExecutor:
    """An executor spinning `nodes`: their evaluations (and `inline_groups`) inline."""
    def write_logs():
        for node in nodes:
            node.write_log()

    executor = ServingExecutor([n.evaluate_group for n in nodes] + list(inline_groups),
                               executor_threads(), after_inline=write_logs,
                               context=nodes[0].context)
    for node in nodes:
        executor.add_node(node)
    return executor


def _wake_on_shutdown(context, executor, done: threading.Event) -> None:
    """
    Wake the executor once the context is shut down (by rclpy's SIGINT/SIGTERM handler).

    rclpy's signal thread triggers the executors' guard condition and then shuts the contexts
    down; an executor that wakes in between finds the context still valid and waits again,
    with nothing left to wake it (seen about once in ten SIGINTs here). Polling closes that
    window within `SHUTDOWN_POLL_S`. Returns when `done` is set.
    """
    while not done.wait(SHUTDOWN_POLL_S):
        if not context.ok():
            executor.wake()
            return


def main(args=None) -> int:
    """
    Entry point `randvib_node`: run the node until SIGINT or SIGTERM.

    Exit status 2 on bad parameters, 1 when rcl or the middleware refuses to start (one line
    on stderr either way).
    """
    warnings.simplefilter('ignore', RandvibWarning)  # returned in each response instead
    try:
        rclpy.init(args=args)
    except _rclpy.RCLError as exc:                  # e.g. ROS_SECURITY_* without a keystore
        print(f'randvib_node: error: {_one_line(exc)}', file=sys.stderr)
        return EXIT_MIDDLEWARE
    node = None
    executor = None
    watch_done = threading.Event()
    watch = None
    status = 0
    try:
        node = RandvibNode()
        executor = node_executor(node)
        watch = threading.Thread(target=_wake_on_shutdown,
                                 args=(node.context, executor, watch_done), daemon=True)
        watch.start()
        executor.spin()
    except RandvibError as exc:
        print(f'randvib_node: error: {exc}', file=sys.stderr)
        status = EXIT_BAD_PARAMETERS
    except _rclpy.RCLError as exc:
        # A signal can shut the context down while the executor rebuilds its wait set: that
        # is the clean stop asked for. Otherwise the middleware refused, e.g. security.
        if node is None or node.context.ok():
            print(f'randvib_node: error: {_one_line(exc)}', file=sys.stderr)
            status = EXIT_MIDDLEWARE
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        watch_done.set()
        if watch is not None:
            watch.join()
        if node is not None:
            node.stop()
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
