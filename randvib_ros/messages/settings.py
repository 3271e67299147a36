"""
The node's parameters: their specification and their validation into core objects.

Pure Python (no rclpy): the node builds its parameter descriptors from `PARAMETERS` and turns
the values in force into a `NodeSettings` with `settings_from_parameters`, which raises
`RandvibError` with a one-line reason for a value it refuses.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
import contextlib
from dataclasses import dataclass
from functools import cached_property
import os

from randvib_ros.core.damping import DEFAULT_DAMPING_RATIO, as_damping
from randvib_ros.core.errors import InputError, require, show
from randvib_ros.core.methods import METHODS, method_list
from randvib_ros.core.modal import MAX_MODE_SPEC_CHARS, ModalModel, parse_mode_spec
from randvib_ros.core.placement import PlacementCache
from randvib_ros.core.psd import MAX_BREAKPOINT_CHARS, MAX_BREAKPOINTS, PRESET_NAMES, PsdSpec
from randvib_ros.core.sweep import CHUNK_BYTES
from randvib_ros.io.input_files import confined_to, inside
from randvib_ros.io.models import (
    BUILTIN_PREFIX,
    DEFAULT_MODEL,
    cutoff_for_psd,
    load_model,
    split_source,
)
from randvib_ros.io.psd_files import DEFAULT_PSD, psd_file_path, resolve_psd
from randvib_ros.recording.layout import FLUSH_MODES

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

MIN_LOG_SIZE = 1 << 20
"""Smallest non-zero `log_max_size` [B] (1 MiB, one chunk): below it every call opened two
files and rewrote metadata.yaml (evaluate p50 113 -> 615 ms after 900 calls at 1 B)."""

MIN_LOG_DURATION_S = 1.0
"""Smallest non-zero `log_max_duration` [s]: one chunk flush period."""

MAX_PATH_CHARS = 4096
"""Longest path parameter (`model`, `log_path`, `data_dir`, `log_dir`) [characters]: the
Linux PATH_MAX."""

MAX_WORD_CHARS = 64
"""Longest one-word parameter (`method`, `service_introspection`) [characters]."""


@dataclass(frozen=True)
class Rule:
    """
    What a parameter's value must be, stated once: its words, its check and its bounds.

    Attributes
    ----------
    text : str
        The rule in words, with the value's type ('an integer from 1 to 10000000').
    check : callable or None
        True for a value that follows the rule; None when the value is checked where it is
        read (a model or PSD file, a mode list), with a message of its own.
    bounds : (float, float) or None
        Inclusive bounds of a number, for the ROS descriptor's range (the check may
        exclude the ends, or allow 0 below them).

    """

    text: str
    check: Callable[[object], bool] | None = None
    bounds: tuple[float, float] | None = None


def words(text: str) -> Rule:
    """A text parameter's rule, checked where its value is read."""
    return Rule(text)


def one_of(choices: Collection[str]) -> Rule:
    """One of `choices`."""
    return Rule(f"one of {', '.join(choices)}", lambda value: value in choices)


def _is_integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def integers(low: int, high: int, zero: bool = False) -> Rule:
    """An integer from `low` to `high`, or also 0 with `zero`."""
    text = f'an integer from {low} to {high}'
    return Rule(f'0 or {text}' if zero else text,
                lambda value: _is_integer(value) and (
                    low <= value <= high or (zero and value == 0)),
                (0 if zero else low, high))


def _number_text(value: float) -> str:
    return f'{value:g}'.replace('e+0', 'e').replace('e+', 'e')         # 1e9, not 1e+09


def numbers(low: float, high: float, zero: bool = False, ends: bool = True) -> Rule:
    """A number from `low` to `high` (`ends` False: both excluded), or also 0 with `zero`."""
    low_text, high_text = _number_text(low), _number_text(high)
    if ends:
        text = f'a number from {low_text} to {high_text}'

        def inside_range(value):
            return low <= value <= high
    else:
        text = f'a number in ({low_text}, {high_text}), ends excluded'

        def inside_range(value):
            return low < value < high
    return Rule(f'0 or {text}' if zero else text,
                lambda value: _is_number(value) and (
                    inside_range(value) or (zero and value == 0)),
                (0.0 if zero else float(low), float(high)))


@dataclass(frozen=True)
class ParameterSpec:
    """
    One node parameter: name, default, documentation and the rule its value follows.

    Its ROS descriptor's constraints and range, and the message refusing a value, all come
    from `rule` (with `unit` and `max_chars`).

    Attributes
    ----------
    name : str
        Parameter name.
    default : str, int or float
        Value when neither the command line nor a params file sets it (its type is the
        parameter's type).
    description : str
        What it is, with its unit in brackets.
    rule : Rule
        What a value must be.
    unit : str or None
        The value's unit, stated after the rule ('B', 's').
    max_chars : int or None
        Longest value of a text parameter [characters].
    read_only : bool
        Set at start-up only (ROS `read_only`: `set_parameters` refuses it later).

    """

    name: str
    default: str | int | float
    description: str
    rule: Rule
    unit: str | None = None
    max_chars: int | None = None
    read_only: bool = False

    @property
    def constraints(self) -> str:
        """The rule in words, as the descriptor states it (ROS `additional_constraints`)."""
        text = f'{self.rule.text} [{self.unit}]' if self.unit else self.rule.text
        if self.rule.check is None and self.max_chars is not None:
            text = f'{text}; at most {self.max_chars} characters'
        return text

    @property
    def range(self) -> tuple[float, float] | None:
        """Inclusive bounds of a number (the descriptor's range), else None."""
        return self.rule.bounds

    def refusal(self, value) -> InputError:
        """The one-line error refusing `value`: the parameter, its rule and the value."""
        return InputError(f'{self.name} must be {self.constraints}, got {show(value)}')

    def checked(self, value):
        """`value` if it follows the rule (or is checked elsewhere); else raise `refusal`."""
        if self.rule.check is not None and not self.rule.check(value):
            raise self.refusal(value)
        return value


PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec('model', DEFAULT_MODEL,
                  'modal model of the secondary structure, loaded at start-up and on change '
                  '(set it again to read a changed file)',
                  words(f"'{DEFAULT_MODEL}' or a model file; at run time a file must lie inside "
                        'data_dir'), max_chars=MAX_PATH_CHARS),
    ParameterSpec('psd', DEFAULT_PSD,
                  'base acceleration PSD [g^2/Hz]: a preset, a CSV file (Hz, g^2/Hz) or '
                  "breakpoints 'F:S,F:S' (Hz:g^2/Hz), log-log between them",
                  words(f"one of {', '.join(PRESET_NAMES)}, a CSV path (at run time inside "
                        f"data_dir) or 'F:S,F:S'; at most {MAX_BREAKPOINTS} breakpoints"),
                  max_chars=MAX_BREAKPOINT_CHARS),
    ParameterSpec('damping_ratio', DEFAULT_DAMPING_RATIO,
                  'modal viscous damping ratio zeta [-] (Q = 1 / (2 zeta)) used when a request '
                  'leaves damping_ratio at zero',
                  numbers(0, 1, ends=False)),
    ParameterSpec('modes', 'all',
                  "structure modes kept when a request leaves modes empty: 'all', 'auto' "
                  "(the paper's 1 % effective-mass rule) or 1-based numbers '1-5,7'",
                  words("'all', 'auto' or 1-based mode numbers of the model"),
                  max_chars=MAX_MODE_SPEC_CHARS),
    ParameterSpec('method', 'modal',
                  f'coupled method used when a request leaves method empty: {method_list(True)}',
                  one_of(METHODS), max_chars=MAX_WORD_CHARS),
    ParameterSpec('max_sweep_points', DEFAULT_MAX_SWEEP_POINTS,
                  'largest sweep grid (fc_hz x mu) a goal may ask for; larger ones are refused '
                  'up front [-]',
                  integers(1, MAX_SWEEP_POINTS_LIMIT)),
    ParameterSpec('max_sweep_memory', DEFAULT_MAX_SWEEP_MEMORY,
                  'most working memory a sweep goal may need (64 MiB of chunks plus 80 B a '
                  'point); goals that need more are refused up front [B]',
                  integers(CHUNK_BYTES, MAX_SWEEP_MEMORY_LIMIT), unit='B'),
    ParameterSpec('log_path', '',
                  "MCAP log of every evaluate request and response, sweep result and model "
                  "info: a '.mcap' file, or a folder of numbered files (rosbag2 layout); "
                  'empty = no recording; a change closes the current log and opens the new one',
                  words("empty, a path ending in '.mcap', or a folder path; at run time inside "
                        'log_dir'), max_chars=MAX_PATH_CHARS),
    ParameterSpec('log_max_size', 0,
                  'split the log into numbered files before one exceeds this size [B]; '
                  '0 = no size limit (rosbag2 --max-bag-size)',
                  integers(MIN_LOG_SIZE, MAX_LOG_SIZE, zero=True), unit='B'),
    ParameterSpec('log_max_duration', 0.0,
                  'split the log into numbered files each spanning at most this time [s]; '
                  '0 = no time limit (rosbag2 --max-bag-duration)',
                  numbers(MIN_LOG_DURATION_S, 1e9, zero=True), unit='s'),
    ParameterSpec('log_flush', 'chunk',
                  "when the log reaches the OS: 'chunk' (1 MiB or 1 s at a time, after the "
                  "responses: a SIGKILL loses up to the last second), 'message' (each call, "
                  "sweep result and model info written before its response: a SIGKILL loses "
                  "nothing answered) or 'fsync' ('message' forced to the disk: a power loss "
                  'loses nothing answered; milliseconds a call)',
                  one_of(FLUSH_MODES), max_chars=MAX_WORD_CHARS),
    ParameterSpec('service_introspection', 'off',
                  'publish every evaluate request and response on '
                  "~/evaluate_component/_service_event (rcl service introspection, what "
                  "'randvib bag record' and 'ros2 bag record --services' record): 'off', "
                  "'metadata' (event times and ids) or 'contents' (with the messages)",
                  one_of(INTROSPECTION_STATES), max_chars=MAX_WORD_CHARS),
    ParameterSpec('data_dir', '',
                  'the folder whose model and PSD files may be named at run time (start-up '
                  'only); empty = run-time changes of model and psd name built-in models, '
                  'presets and breakpoints only',
                  words('empty or an existing folder; read-only'),
                  max_chars=MAX_PATH_CHARS, read_only=True),
    ParameterSpec('log_dir', '',
                  'the folder inside which log_path may be set at run time (start-up only); '
                  'empty = log_path is set at start-up only',
                  words('empty or an existing folder; read-only'),
                  max_chars=MAX_PATH_CHARS, read_only=True),
)
"""The node's parameters, in declaration order."""

SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}
"""Each parameter's specification, by name."""

PARAMETER_DEFAULTS: dict[str, str | int | float] = {p.name: p.default for p in PARAMETERS}
"""Default value of each parameter."""


def converted_value(spec: ParameterSpec, value):
    """
    `value` as the type of parameter `spec`, where nothing the user typed is lost; else None.

    A value of the parameter's type is itself. An integer given for a double becomes that
    number (``log_max_duration:=600`` is 600.0 s) and for a string its digits
    (``modes:=3`` is '3'); ROS types ``-p`` values by their look and refuses such integers.
    Booleans, arrays and other mismatches give None.
    """
    kind = type(spec.default)
    if isinstance(value, bool):
        return None
    if type(value) is kind:
        return value
    if isinstance(value, int) and kind in (float, str):
        return kind(value)
    return None
RUN_TIME_PATHS = ('model', 'psd', 'log_path')
"""Parameters that name files; at run time a new value must lie inside data_dir or log_dir."""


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
    log_flush : str
        'chunk', 'message' or 'fsync': when logged messages reach the OS (and the disk).
    service_introspection : str
        'off', 'metadata' or 'contents': what the evaluate service publishes on its event
        topic.
    data_dir, log_dir : str
        The folders run-time model and PSD files, and run-time logs, must lie in ('' = none).
    startup : tuple of (str, str)
        The start-up values of `RUN_TIME_PATHS` (setting one of them again is allowed).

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
    log_flush: str = 'chunk'
    service_introspection: str = 'off'
    data_dir: str = ''
    log_dir: str = ''
    startup: tuple[tuple[str, str], ...] = ()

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
                'log_max_duration': self.log_max_duration, 'log_flush': self.log_flush,
                'service_introspection': self.service_introspection,
                'data_dir': self.data_dir, 'log_dir': self.log_dir}


def settings_from_parameters(values: Mapping[str, object], previous: NodeSettings | None = None,
                             changed: Collection[str] = ()) -> NodeSettings:
    """
    Validate parameter values (missing ones take their defaults) into `NodeSettings`.

    Without `previous` these are the node's start-up parameters (the operator's): `model`,
    `psd` and `log_path` may name any path. With `previous`, the settings in force, they
    are a run-time change of the parameters named in `changed` (anyone on the ROS graph can
    ask for one): a new file value must lie inside `data_dir` (`model`, `psd`, and every
    file they lead to) or `log_dir` (`log_path`), see `check_run_time_paths`; the model and
    PSD are read again only when `model` or `psd` is among `changed`.

    Raises
    ------
    RandvibError
        With a one-line message naming the parameter, the rule and the value.

    """
    merged = {**PARAMETER_DEFAULTS, **values}
    for spec in PARAMETERS:                   # first: nothing longer is parsed or echoed
        text = merged[spec.name]
        if spec.max_chars is not None and isinstance(text, str) and len(text) > spec.max_chars:
            raise InputError(f'{spec.name} must be at most {spec.max_chars} characters, got '
                             f'{len(text)} characters')
        if isinstance(text, str) and '\x00' in text:       # no path or word holds one
            raise InputError(f'{spec.name} must not contain NUL characters, got {show(text)}')
    data_dir, log_dir = (str(merged[k]).strip() for k in ('data_dir', 'log_dir'))
    if previous is None:
        startup = tuple((k, str(merged[k]).strip()) for k in RUN_TIME_PATHS)
    else:
        startup = previous.startup
        check_run_time_paths(merged, dict(startup), data_dir, log_dir)
    psd_spec = str(merged['psd'])
    if previous is None or {'model', 'psd'} & set(changed):
        first = dict(startup)
        with _reading(psd_spec, first['psd'], previous, data_dir):
            psd = resolve_psd(psd_spec)
        source = str(merged['model'])
        with _reading(source, first['model'], previous, data_dir):
            model = load_model(source, default_cutoff_hz=cutoff_for_psd(psd))
    else:
        psd, model = previous.psd, previous.model
    damping_ratio = float(SPECS['damping_ratio'].checked(merged['damping_ratio']))
    as_damping(damping_ratio)                               # and the core's own limits
    modes = str(merged['modes']).strip()
    spec = parse_mode_spec(modes)
    if isinstance(spec, list):
        require(bool(spec) and all(1 <= n <= model.mode_count for n in spec), 'modes',
                f'be 1-based mode numbers from 1 to {model.mode_count} ({model.source})',
                modes)
    method = SPECS['method'].checked(str(merged['method']).strip())
    limit = SPECS['max_sweep_points'].checked(merged['max_sweep_points'])
    memory = SPECS['max_sweep_memory'].checked(merged['max_sweep_memory'])
    log_path = str(merged['log_path']).strip()
    log_max_size = SPECS['log_max_size'].checked(merged['log_max_size'])
    log_max_duration = SPECS['log_max_duration'].checked(merged['log_max_duration'])
    log_flush = SPECS['log_flush'].checked(str(merged['log_flush']).strip())
    introspection = SPECS['service_introspection'].checked(
        str(merged['service_introspection']).strip())
    return NodeSettings(model=model, psd=psd, psd_spec=psd_spec, damping_ratio=damping_ratio,
                        modes=modes or 'all', method=method, max_sweep_points=int(limit),
                        max_sweep_memory=int(memory),
                        log_path=log_path, log_max_size=int(log_max_size),
                        log_max_duration=float(log_max_duration), log_flush=log_flush,
                        service_introspection=introspection, data_dir=data_dir,
                        log_dir=log_dir, startup=startup)


def check_run_time_paths(values: Mapping[str, object], startup: Mapping[str, str],
                         data_dir: str, log_dir: str) -> None:
    """
    Refuse a run-time `model`, `psd` or `log_path` that names a file outside its folder.

    A value equal to the start-up one (the operator's) is accepted as it is. Otherwise a
    model file (and a `mass_matrix` option) and a PSD file must resolve inside `data_dir`
    and a log path inside `log_dir`: no '..' component, and no symbolic link leading out
    (the check resolves them). The refusal states the rule and never whether the file
    exists; with the folder empty, only built-in models, presets, breakpoints and an empty
    `log_path` are accepted.
    """
    model = str(values['model']).strip()
    if model != startup['model'] and not model.startswith(BUILTIN_PREFIX):
        path, options = split_source(model)
        for item in (path, options.get('mass_matrix')):
            if item:
                _require_inside(item, 'model', data_dir, 'data_dir', 'a built-in model')
    psd = str(values['psd']).strip()
    path = psd_file_path(psd)
    if psd != startup['psd'] and path is not None:
        _require_inside(path, 'psd', data_dir, 'data_dir',
                        f'a preset ({", ".join(PRESET_NAMES)}), breakpoints')
    log_path = str(values['log_path']).strip()
    if log_path and log_path != startup['log_path']:
        _require_inside(log_path, 'log_path', log_dir, 'log_dir', 'empty')


def _require_inside(path: str, field: str, root: str, root_name: str, otherwise: str) -> None:
    if root and '..' not in path.split(os.sep) and inside(path, root):
        return
    if root:
        rule = (f"be {otherwise} or a path inside {root_name} {root} at run time (no '..', "
                'no symbolic link leading out)')
    else:
        rule = (f'be {otherwise} at run time ({root_name} is empty: files are named at '
                'start-up only)')
    raise InputError(f'{field} must {rule}, got {show(path)}')


def _reading(value: str, startup_value: str, previous: NodeSettings | None, data_dir: str):
    """Confine the files a run-time value leads to (not a start-up value) to `data_dir`."""
    if previous is None or value.strip() == startup_value or not data_dir:
        return contextlib.nullcontext()
    return confined_to(data_dir)
