"""
The node's parameters: their specification and their validation into core objects.

Pure Python (no rclpy): the node builds its parameter descriptors from `PARAMETERS` and turns
the values in force into a `NodeSettings` with `settings_from_parameters`, which raises
`RandvibError` with a one-line reason for a value it refuses.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

from randvib_ros.core.analysis import PlacementCache
from randvib_ros.core.coupled import METHODS, method_list
from randvib_ros.core.damping import DEFAULT_DAMPING_RATIO, as_damping
from randvib_ros.core.errors import require
from randvib_ros.core.modal import ModalModel, parse_mode_spec
from randvib_ros.core.psd import PRESET_NAMES, PsdSpec
from randvib_ros.core.sweep import CHUNK_BYTES
from randvib_ros.io.models import DEFAULT_MODEL, cutoff_for_psd, load_model
from randvib_ros.io.psd_files import DEFAULT_PSD, resolve_psd

DEFAULT_MAX_SWEEP_POINTS = 1_000_000
"""Default limit of a sweep goal's grid [points]: about a minute of work, tens of MB."""

MAX_SWEEP_POINTS_LIMIT = 10_000_000
"""Highest value `max_sweep_points` accepts [points]: a grid's own arrays take about 50 bytes a
point (0.5 GB here); the evaluation itself runs in bounded chunks."""

DEFAULT_MAX_SWEEP_MEMORY = 1 << 30
"""Default memory limit of a sweep goal [B]: above what `max_sweep_points` allows at most."""

MAX_SWEEP_MEMORY_LIMIT = 1 << 40
"""Highest value `max_sweep_memory` accepts [B]."""

INTROSPECTION_STATES = ('off', 'metadata', 'contents')
"""Values of the `service_introspection` parameter."""

MAX_LOG_SIZE = 2**62
"""Largest `log_max_size` accepted [B]."""


@dataclass(frozen=True)
class ParameterSpec:
    """
    One node parameter: name, default, unit, documentation and numeric range.

    Attributes
    ----------
    name : str
        Parameter name.
    default : str, int or float
        Value when neither the command line nor a params file sets it (its type is the
        parameter's type).
    description : str
        What it is, with its unit in brackets.
    constraints : str
        The rule a value must follow, in words (ROS `additional_constraints`).
    range : (float, float) or None
        Inclusive bounds for a number (the validator may exclude the ends).

    """

    name: str
    default: str | int | float
    description: str
    constraints: str
    range: tuple[float, float] | None = None


PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec('model', DEFAULT_MODEL,
                  'modal model of the secondary structure, loaded at start-up and on change',
                  f"'{DEFAULT_MODEL}'"),
    ParameterSpec('psd', DEFAULT_PSD,
                  'base acceleration PSD [g^2/Hz]: a preset, a CSV file (Hz, g^2/Hz) or '
                  "breakpoints 'F:S,F:S' (Hz:g^2/Hz), log-log between them",
                  f"one of {', '.join(PRESET_NAMES)}, a CSV path or 'F:S,F:S'"),
    ParameterSpec('damping_ratio', DEFAULT_DAMPING_RATIO,
                  'modal viscous damping ratio zeta [-] (Q = 1 / (2 zeta)) used when a request '
                  'leaves damping_ratio at zero',
                  'in (0, 1), ends excluded', (0.0, 1.0)),
    ParameterSpec('modes', 'all',
                  "structure modes kept when a request leaves modes empty: 'all', 'auto' "
                  "(the paper's 1 % effective-mass rule) or 1-based numbers '1-5,7'",
                  "'all', 'auto' or 1-based mode numbers of the model"),
    ParameterSpec('method', 'modal',
                  f'coupled method used when a request leaves method empty: {method_list(True)}',
                  f"one of {', '.join(METHODS)}"),
    ParameterSpec('max_sweep_points', DEFAULT_MAX_SWEEP_POINTS,
                  'largest sweep grid (fc_hz x mu) a goal may ask for; larger ones are refused '
                  'up front [-]',
                  f'an integer from 1 to {MAX_SWEEP_POINTS_LIMIT}', (1, MAX_SWEEP_POINTS_LIMIT)),
    ParameterSpec('max_sweep_memory', DEFAULT_MAX_SWEEP_MEMORY,
                  'most working memory a sweep goal may need (64 MiB of chunks plus 80 B a '
                  'point); goals that need more are refused up front [B]',
                  f'an integer from {CHUNK_BYTES} to {MAX_SWEEP_MEMORY_LIMIT}',
                  (CHUNK_BYTES, MAX_SWEEP_MEMORY_LIMIT)),
    ParameterSpec('log_path', '',
                  "MCAP log of every evaluate request and response, sweep result and model "
                  "info: a '.mcap' file, or a folder of numbered files (rosbag2 layout); "
                  'empty = no recording; a change closes the current log and opens the new one',
                  "empty, a path ending in '.mcap', or a folder path"),
    ParameterSpec('log_max_size', 0,
                  'split the log into numbered files before one exceeds this size [B]; '
                  '0 = no size limit (rosbag2 --max-bag-size)',
                  f'an integer from 0 to {MAX_LOG_SIZE}', (0, MAX_LOG_SIZE)),
    ParameterSpec('log_max_duration', 0.0,
                  'split the log into numbered files each spanning at most this time [s]; '
                  '0 = no time limit (rosbag2 --max-bag-duration)',
                  'from 0 to 1e9', (0.0, 1e9)),
    ParameterSpec('service_introspection', 'off',
                  'publish every evaluate request and response on '
                  "~/evaluate_component/_service_event (rcl service introspection, what "
                  "'randvib bag record' and 'ros2 bag record --services' record): 'off', "
                  "'metadata' (event times and ids) or 'contents' (with the messages)",
                  f"one of {', '.join(INTROSPECTION_STATES)}"),
)
"""The node's parameters, in declaration order."""

PARAMETER_DEFAULTS: dict[str, str | int | float] = {p.name: p.default for p in PARAMETERS}
"""Default value of each parameter."""


@dataclass(frozen=True)
class NodeSettings:
    """
    The parameters in force, validated and resolved into core objects.

    Attributes
    ----------
    model : ModalModel
        The loaded structure (its `source` is the `model` parameter).
    psd : PsdSpec
        Base acceleration PSD [(m/s^2)^2/Hz].
    psd_spec : str
        The `psd` parameter as given.
    damping_ratio : float
        Default modal damping ratio [-].
    modes : str
        Default mode selection, as given ('all', 'auto' or '1-5,7').
    method : str
        Default coupled method.
    max_sweep_points : int
        Largest sweep grid accepted [points].
    max_sweep_memory : int
        Most working memory a sweep may need [B].
    log_path : str
        MCAP log file or folder; empty = no recording.
    log_max_size : int
        Size after which the log continues in a new numbered file [B]; 0 = none.
    log_max_duration : float
        Time span after which the log continues in a new numbered file [s]; 0 = none.
    service_introspection : str
        'off', 'metadata' or 'contents': what the evaluate service publishes on its event
        topic.

    """

    model: ModalModel
    psd: PsdSpec
    psd_spec: str
    damping_ratio: float
    modes: str
    method: str
    max_sweep_points: int = DEFAULT_MAX_SWEEP_POINTS
    max_sweep_memory: int = DEFAULT_MAX_SWEEP_MEMORY
    log_path: str = ''
    log_max_size: int = 0
    log_max_duration: float = 0.0
    service_introspection: str = 'off'

    @cached_property
    def placements(self) -> PlacementCache:
        """Placements resolved on this model and PSD, shared by the requests they serve."""
        return PlacementCache(self.model, self.psd)

    def values(self) -> dict[str, str | float]:
        """The parameter values these settings came from."""
        return {'model': self.model.source, 'psd': self.psd_spec,
                'damping_ratio': self.damping_ratio, 'modes': self.modes,
                'method': self.method, 'max_sweep_points': self.max_sweep_points,
                'max_sweep_memory': self.max_sweep_memory,
                'log_path': self.log_path, 'log_max_size': self.log_max_size,
                'log_max_duration': self.log_max_duration,
                'service_introspection': self.service_introspection}


def settings_from_parameters(values: Mapping[str, object]) -> NodeSettings:
    """
    Validate parameter values (missing ones take their defaults) into `NodeSettings`.

    Raises
    ------
    RandvibError
        With a one-line message naming the parameter, the rule and the value.

    """
    merged = {**PARAMETER_DEFAULTS, **values}
    psd_spec = str(merged['psd'])
    psd = resolve_psd(psd_spec)
    model = load_model(str(merged['model']), default_cutoff_hz=cutoff_for_psd(psd))
    damping_ratio = float(merged['damping_ratio'])
    as_damping(damping_ratio)
    modes = str(merged['modes']).strip()
    spec = parse_mode_spec(modes)
    if isinstance(spec, list):
        require(bool(spec) and all(1 <= n <= model.mode_count for n in spec), 'modes',
                f'be 1-based mode numbers from 1 to {model.mode_count} ({model.source})',
                modes)
    method = str(merged['method']).strip()
    require(method in METHODS, 'method', f'be one of {", ".join(METHODS)}', method)
    limit = merged['max_sweep_points']
    require(isinstance(limit, int) and 1 <= limit <= MAX_SWEEP_POINTS_LIMIT, 'max_sweep_points',
            f'be an integer from 1 to {MAX_SWEEP_POINTS_LIMIT}', limit)
    memory = merged['max_sweep_memory']
    require(isinstance(memory, int) and CHUNK_BYTES <= memory <= MAX_SWEEP_MEMORY_LIMIT,
            'max_sweep_memory', f'be an integer from {CHUNK_BYTES} to {MAX_SWEEP_MEMORY_LIMIT} '
            '[B]', memory)
    log_path = str(merged['log_path']).strip()
    log_max_size = merged['log_max_size']
    require(isinstance(log_max_size, int) and 0 <= log_max_size <= MAX_LOG_SIZE,
            'log_max_size', f'be an integer from 0 to {MAX_LOG_SIZE} [B]', log_max_size)
    log_max_duration = merged['log_max_duration']
    require(isinstance(log_max_duration, (int, float)) and 0 <= log_max_duration <= 1e9,
            'log_max_duration', 'be from 0 to 1e9 [s]', log_max_duration)
    introspection = str(merged['service_introspection']).strip()
    require(introspection in INTROSPECTION_STATES, 'service_introspection',
            f'be one of {", ".join(INTROSPECTION_STATES)}', introspection)
    return NodeSettings(model=model, psd=psd, psd_spec=psd_spec, damping_ratio=damping_ratio,
                        modes=modes or 'all', method=method, max_sweep_points=int(limit),
                        max_sweep_memory=int(memory),
                        log_path=log_path, log_max_size=int(log_max_size),
                        log_max_duration=float(log_max_duration),
                        service_introspection=introspection)
