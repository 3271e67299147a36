"""
ROS messages <-> core calls: pure functions, no rclpy, shared by the node and the log tools.

A request becomes the keyword arguments of a core call (`request_to_kwargs`,
`goal_to_kwargs`) and a core result becomes a message (`response_from_load`,
`sweep_result_from_grid`, `model_info_from_model`). Messages carry accelerations in [g] and
PSDs in [g^2/Hz]; the core works in SI.
"""

from __future__ import annotations

import array

import numpy as np
from randvib_interfaces.action import Sweep
from randvib_interfaces.msg import ModelInfo, SweepResult
from randvib_interfaces.srv import EvaluateComponent

from randvib_ros.core.analysis import ComponentLoad
from randvib_ros.core.errors import InputError
from randvib_ros.core.modal import MAX_MODE_SPEC_CHARS, ModalModel
from randvib_ros.core.sweep import SweepGrid, check_sweep_size
from randvib_ros.core.units import STANDARD_GRAVITY, accel_psd_to_g2, accel_to_g
from randvib_ros.io.modal_file import model_hash
from randvib_ros.messages.settings import NodeSettings

MAX_REQUEST_WORD_CHARS = 256
"""Longest `direction`, `excitation_direction` or `method` of a request or goal [characters]
(a vector 'ax,ay,az' at full precision takes 70)."""

REQUEST_TEXT_LIMITS = {'direction': MAX_REQUEST_WORD_CHARS,
                       'excitation_direction': MAX_REQUEST_WORD_CHARS,
                       'method': MAX_REQUEST_WORD_CHARS, 'modes': MAX_MODE_SPEC_CHARS}
"""Longest value of each string field of a request or goal [characters]."""


def check_request_text(message) -> None:
    """Refuse a request or goal whose string fields exceed `REQUEST_TEXT_LIMITS`."""
    for field, limit in REQUEST_TEXT_LIMITS.items():
        length = len(getattr(message, field))
        if length > limit:
            raise InputError(f'{field} must be at most {limit} characters, got {length} '
                             'characters')


def float_array(values) -> array.array:
    """A float64[] field value from any array-like (fast path for the message setters)."""
    out = array.array('d')
    out.frombytes(memoryview(np.ascontiguousarray(values, dtype=np.float64)).cast('B'))
    return out


def uint_array(values) -> array.array:
    """A uint32[] field value from a sequence of non-negative integers."""
    return array.array('I', [int(v) for v in values])


def _overrides(damping_ratio: float, modes: str, method: str, defaults: NodeSettings) -> dict:
    """Request overrides, where zero or empty means the node's parameter."""
    return {
        'damping': damping_ratio if damping_ratio != 0 else defaults.damping_ratio,
        'modes': modes if modes.strip() else defaults.modes,
        'method': method.strip() if method.strip() else defaults.method,
    }


def request_to_kwargs(request: EvaluateComponent.Request, defaults: NodeSettings) -> dict:
    """
    Keyword arguments of `evaluate_component` (besides model and psd) for a request.

    Zero `component_mass` [kg] or `mass_ratio` [-] means absent; zero `damping_ratio` and
    empty `modes` or `method` take the node's parameters in `defaults`. Strings over
    `REQUEST_TEXT_LIMITS` are refused (`InputError`).
    """
    check_request_text(request)
    return {
        'node_id': request.node_id,
        'direction': request.direction,
        'excitation': request.excitation_direction,
        'hard_mounted_frequency_hz': request.hard_mounted_frequency,
        'component_mass': request.component_mass,
        'mass_ratio': request.mass_ratio,
        **_overrides(request.damping_ratio, request.modes, request.method, defaults),
    }


def response_from_load(load: ComponentLoad, response: EvaluateComponent.Response | None = None
                       ) -> EvaluateComponent.Response:
    """
    The service response for a successful evaluation: [g], [g^2/Hz], [Hz], [kg].

    Fills `response` (a new, empty one by default). The arrays are assigned as
    `array.array`, which the message setters keep as they are (the constructor would copy
    them element by element).
    """
    out = EvaluateComponent.Response() if response is None else response
    out.success = True
    out.message = ''
    out.sigma_g = float(accel_to_g(load.sigma))
    out.peak_g = float(accel_to_g(load.peak_3sigma))
    out.expected_peak_g = float(accel_to_g(load.expected_peak))
    out.peak_duration_s = float(load.duration_s)
    out.miles_sigma_g = float(accel_to_g(load.miles_sigma))
    out.miles_ratio = float(load.miles_ratio)
    out.interface_sigma_g = float(accel_to_g(load.interface_sigma))
    out.bare_sigma_g = float(accel_to_g(load.bare_sigma))
    out.component_mass_used = float(load.case.component_mass)
    out.mass_ratio_used = float(load.case.mass_ratio)
    out.frequency_hz = float_array(load.freq_hz)
    out.interface_psd = float_array(accel_psd_to_g2(load.interface_psd))
    out.component_psd = float_array(accel_psd_to_g2(load.component_psd))
    out.modes_used = uint_array(load.modes_used)
    out.coupled_frequencies_hz = float_array(load.coupled_frequencies_hz)
    out.warnings = list(load.warnings)
    return out


def response_from_error(message: str) -> EvaluateComponent.Response:
    """The service response for a refused request: `success` false and the one-line reason."""
    return EvaluateComponent.Response(success=False, message=message)


def goal_to_kwargs(goal: Sweep.Goal, defaults: NodeSettings) -> dict:
    """
    Keyword arguments of `sweep_component` (besides model, psd and progress) for a goal.

    A goal over the node's size limits, or with strings over `REQUEST_TEXT_LIMITS`, is
    refused (`InputError`) from its sequences' lengths, before any array is made of them.
    """
    check_request_text(goal)
    check_sweep_size(len(goal.fc_hz), len(goal.mu), defaults.max_sweep_points,
                     defaults.max_sweep_memory)
    return {
        'fc_hz': np.asarray(goal.fc_hz, dtype=float),
        'mu': np.asarray(goal.mu, dtype=float),
        'node_id': goal.node_id,
        'direction': goal.direction,
        'excitation': goal.excitation_direction,
        'max_points': defaults.max_sweep_points,
        'max_memory_bytes': defaults.max_sweep_memory,
        **_overrides(goal.damping_ratio, goal.modes, goal.method, defaults),
    }


def sweep_result_from_grid(grid: SweepGrid, goal: Sweep.Goal, kwargs: dict, model_source: str,
                           stamp=None) -> SweepResult:
    """
    The `SweepResult` of a finished sweep: sigma [g] row-major (n_mu, n_fc), envelope.

    `kwargs` are the `goal_to_kwargs` the sweep ran with (they give the damping and method
    used); `stamp` is a builtin_interfaces/Time (default zero).
    """
    result = SweepResult(
        model_source=model_source,
        node_id=goal.node_id,
        direction=goal.direction,
        excitation_direction=goal.excitation_direction,
        damping_ratio=float(kwargs['damping']),
        method=kwargs['method'],
        modes_used=uint_array(grid.modes_used),
        fc_hz=float_array(grid.fc_hz),
        mu=float_array(grid.mu),
        component_mass=float_array(grid.component_mass),
        sigma_g=float_array(accel_to_g(grid.sigma).ravel()),
        miles_sigma_g=float_array(accel_to_g(grid.miles_sigma).ravel()),
        envelope_sigma_g=float_array(accel_to_g(grid.envelope_sigma)),
        envelope_fc_hz=float_array(grid.envelope_fc_hz),
    )
    if stamp is not None:
        result.stamp = stamp
    return result


def grid_from_sweep_result(result: SweepResult) -> SweepGrid:
    """The core's `SweepGrid` (SI, sigma of shape (n_mu, n_fc)) back from a `SweepResult`."""
    shape = (len(result.mu), len(result.fc_hz))

    def accel(values_g):
        return np.asarray(values_g, dtype=float) * STANDARD_GRAVITY

    return SweepGrid(
        fc_hz=np.asarray(result.fc_hz, dtype=float), mu=np.asarray(result.mu, dtype=float),
        component_mass=np.asarray(result.component_mass, dtype=float),
        sigma=accel(result.sigma_g).reshape(shape),
        miles_sigma=accel(result.miles_sigma_g).reshape(shape),
        envelope_sigma=accel(result.envelope_sigma_g),
        envelope_fc_hz=np.asarray(result.envelope_fc_hz, dtype=float),
        modes_used=[int(m) for m in result.modes_used], method=result.method)


def model_info_from_model(model: ModalModel) -> ModelInfo:
    """The `ModelInfo` message of a loaded model: frequencies [Hz], effective masses [kg]."""
    effective = model.effective_mass
    return ModelInfo(
        source=model.source,
        name=model.name,
        model_hash=model_hash(model),
        total_mass=float(model.total_mass),
        mode_count=model.mode_count,
        frequencies_hz=float_array(model.frequencies_hz),
        effective_mass_x=float_array(effective[:, 0]),
        effective_mass_y=float_array(effective[:, 1]),
        effective_mass_z=float_array(effective[:, 2]),
        node_ids=array.array('i', [int(n) for n in model.node_ids]),
    )


def message_to_dict(message) -> dict:
    """Any generated ROS message as plain Python (lists, floats, ints, str), field order kept."""
    out = {}
    for name in message.get_fields_and_field_types():
        out[name] = _plain(getattr(message, name))
    return out


def _plain(value):
    if hasattr(value, 'get_fields_and_field_types'):
        return message_to_dict(value)
    if isinstance(value, (array.array, list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, np.generic):
        return value.item()
    return value
