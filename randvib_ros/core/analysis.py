"""One component on one structure: the request, its validation and the full result."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
import math
import threading
import warnings

import numpy as np

from randvib_ros.core.coupled import (
    METHODS,
    CoupledSystem,
    bare_transfer,
    component_transfer,
    flat_psd_response,
)
from randvib_ros.core.damping import DEFAULT_DAMPING_RATIO, Damping, as_damping
from randvib_ros.core.errors import InputError, RandvibWarning, require, show
from randvib_ros.core.estimates import expected_peak_factor, miles_rms
from randvib_ros.core.excitation import parse_axis, parse_excitation
from randvib_ros.core.modal import (
    ModalModel,
    ModeSelection,
    mode_choice,
    select_modes,
    solve_modes,
)
from randvib_ros.core.psd import PsdSpec
from randvib_ros.core.receptance import ReceptanceTransfer
from randvib_ros.core.spectral import (
    ModalTransfer,
    spectral_moment,
    spectral_moments,
)
from randvib_ros.core.truss import assemble_truss, paper_truss

POINTS_PER_OCTAVE = 48
"""Density of the default output frequency grid [1/octave]."""

DEFAULT_DURATION_S = 120.0
"""Test duration for the expected largest peak [s] (a typical qualification run per axis)."""

MAX_MASS_RATIO = 1.0
"""Largest component-to-structure mass ratio accepted [-]."""

MIN_MASS_RATIO = 1e-12
"""Smallest component-to-structure mass ratio accepted [-]. A lighter component does not load
the structure (its results equal those at 1e-12 to about 1e-7), and below about 1e-30 double
precision no longer resolves it: sigma grows without bound instead of levelling off."""

FC_RANGE_FACTOR = 1000.0
"""Decades allowed between f_c and the structure's modes [-]: f_c must lie from the lowest
fixed-base frequency / `FC_RANGE_FACTOR` to the highest x `FC_RANGE_FACTOR`. Farther out the
component is rigid or isolated (sigma has levelled off to its limit), and the coupled
eigenproblem, whose stiffness mixes (f_c / f_structure)^2, loses double precision."""


@dataclass(frozen=True)
class Placement:
    """
    Where and how components are evaluated: one node and direction of one structure.

    Attributes
    ----------
    node_id : int
        Structure node carrying the component.
    axis : int
        Component direction (0 = x, 1 = y, 2 = z).
    dof : int
        Row of the model's mode shapes for that node and axis.
    excitation : (n_inputs, 3) float
        Unit vectors of the uncorrelated base inputs.
    damping : Damping
        Modal damping.
    selection : ModeSelection
        Structure modes kept.
    method : str
        'modal', 'paper' or 'receptance' (see `randvib_ros.core.coupled.METHODS`).
    structure_freq_hz : (N,) float
        Kept fixed-base frequencies [Hz].
    mount_shapes : (N,) float
        Their shapes at the mounting DOF [kg^-1/2].
    participation : (N, n_inputs) float
        Their participation factors along each input, l R [kg^1/2].
    rigid_motion : (n_inputs,) float
        Mounting-DOF rigid-body motion per unit base motion [-].

    """

    node_id: int
    axis: int
    dof: int
    excitation: np.ndarray
    damping: Damping
    selection: ModeSelection
    method: str
    structure_freq_hz: np.ndarray
    mount_shapes: np.ndarray
    participation: np.ndarray
    rigid_motion: np.ndarray

    @property
    def structure(self) -> tuple:
        """(frequencies [Hz], mount shapes, participation, rigid motion) of the kept modes."""
        return (self.structure_freq_hz, self.mount_shapes, self.participation,
                self.rigid_motion)

    @cached_property
    def coupled_system(self) -> CoupledSystem:
        """The structure's side of the coupled eigenproblem here, formed once."""
        return CoupledSystem.of(*self.structure)


@dataclass(frozen=True)
class ComponentCase:
    """
    A validated component request: a placement and one component.

    Attributes
    ----------
    placement : Placement
        Node, direction, inputs, modes, damping and method.
    component_mass : float
        m_c [kg].
    mass_ratio : float
        m_c / total structure mass [-].
    hard_mounted_frequency_hz : float
        f_c [Hz].

    """

    placement: Placement
    component_mass: float
    mass_ratio: float
    hard_mounted_frequency_hz: float

    node_id = property(lambda self: self.placement.node_id, doc='Structure node.')
    axis = property(lambda self: self.placement.axis, doc='Component axis (0, 1, 2).')
    dof = property(lambda self: self.placement.dof, doc='Row of the mode shapes.')
    excitation = property(lambda self: self.placement.excitation, doc='Input unit vectors.')
    damping = property(lambda self: self.placement.damping, doc='Modal damping.')
    selection = property(lambda self: self.placement.selection, doc='Kept modes.')
    method = property(lambda self: self.placement.method, doc='Method name.')


@dataclass(frozen=True)
class ComponentLoad:
    """
    Everything an evaluation yields, SI units (accelerations [m/s^2], PSDs [(m/s^2)^2/Hz]).

    Attributes
    ----------
    case : ComponentCase
        The validated request.
    sigma : float
        RMS absolute acceleration of the component sigma_delta.
    interface_sigma : float
        RMS acceleration of the mounting point, component attached.
    bare_sigma : float
        RMS acceleration of the mounting point, bare structure.
    miles_sigma : float
        Miles' equation with the bare mount PSD at f_c and Q = 1 / (2 zeta).
    zero_crossing_rate_hz : float
        Rate of zero up-crossings of the component acceleration [Hz].
    peak_factor : float
        Expected largest peak over `duration_s` in sigmas [-] (Davenport).
    duration_s : float
        Duration of the peak estimate [s].
    coupled_frequencies_hz : (N+1,) float
        Natural frequencies with the component attached [Hz].
    freq_hz : (n,) float
        Output grid [Hz].
    input_psd, bare_psd, interface_psd, component_psd : (n,) float
        Base input, bare mount, coupled mount (Eq. 26) and component PSDs on `freq_hz`.
    warnings : tuple of str
        Suspicious but valid input.

    """

    case: ComponentCase
    sigma: float
    interface_sigma: float
    bare_sigma: float
    miles_sigma: float
    zero_crossing_rate_hz: float
    peak_factor: float
    duration_s: float
    coupled_frequencies_hz: np.ndarray
    freq_hz: np.ndarray
    input_psd: np.ndarray
    bare_psd: np.ndarray
    interface_psd: np.ndarray
    component_psd: np.ndarray
    warnings: tuple[str, ...]

    @property
    def peak_3sigma(self) -> float:
        """Three-sigma peak [m/s^2], the usual design value."""
        return 3.0 * self.sigma

    @property
    def expected_peak(self) -> float:
        """Expected largest peak over `duration_s` [m/s^2]."""
        return self.peak_factor * self.sigma

    @property
    def miles_ratio(self) -> float:
        """Miles over the coupled method [-] (above 1: Miles is conservative)."""
        return self.miles_sigma / self.sigma if self.sigma > 0 else math.inf

    @property
    def interface_force_rms(self) -> float:
        """RMS force in the component's connection [N]: m_c times its absolute acceleration."""
        return self.case.component_mass * self.sigma

    @property
    def interface_force_psd(self) -> np.ndarray:
        """PSD of the connection force on `freq_hz` [N^2/Hz], for force-limited testing."""
        return self.case.component_mass**2 * self.component_psd

    @property
    def modes_used(self) -> list[int]:
        """1-based structure modes kept."""
        return self.case.selection.numbers


def default_output_grid(psd: PsdSpec) -> np.ndarray:
    """Log-spaced frequencies [Hz] over the PSD band, `POINTS_PER_OCTAVE` per octave."""
    f_lo, f_hi = psd.band_hz
    count = int(math.ceil(POINTS_PER_OCTAVE * math.log2(f_hi / f_lo))) + 1
    return np.geomspace(f_lo, f_hi, count)


def resolve_placement(model: ModalModel, psd: PsdSpec, *, node_id: int, direction: str,
                      excitation=None, damping=DEFAULT_DAMPING_RATIO,
                      modes: str | Sequence[int] = 'all', method: str = 'modal') -> Placement:
    """Validate a node, direction, excitation, damping, mode selection and method."""
    axis = parse_axis(direction)
    dof = model.dof_index(int(node_id), axis)
    inputs = parse_excitation(excitation, axis, model.axes)
    require(method in METHODS, 'method', f'be one of {", ".join(METHODS)}', method)
    selection = select_modes(model, modes, axis, inputs, psd.band_hz[1])
    keep = selection.indices
    return Placement(
        node_id=int(node_id), axis=axis, dof=dof, excitation=inputs,
        damping=as_damping(damping), selection=selection, method=method,
        structure_freq_hz=model.frequencies_hz[keep], mount_shapes=model.shapes[dof, keep],
        participation=model.participation[keep] @ inputs.T, rigid_motion=inputs[:, axis])


PLACEMENT_FIELDS = ('node_id', 'direction', 'excitation', 'damping', 'modes', 'method')
"""Request fields that `resolve_placement` takes (the rest describe the component)."""


@dataclass(frozen=True)
class BareResponse:
    """
    The mounting DOF of the bare structure (no component) under the PSD.

    Attributes
    ----------
    transfer : ModalTransfer
        Absolute acceleration per unit base acceleration, batch (n_inputs,) [-].
    mean_square : float
        Its mean square over the PSD, summed over the inputs [(m/s^2)^2].
    psd : (n,) float
        Its PSD on the PSD's default output grid [(m/s^2)^2/Hz] (read-only).

    """

    transfer: ModalTransfer
    mean_square: float
    psd: np.ndarray

    def psd_at(self, freq_hz: float, base_psd: PsdSpec) -> float:
        """Its PSD at one frequency `freq_hz` [Hz] under `base_psd` [(m/s^2)^2/Hz]."""
        return float(self.transfer.power(freq_hz).sum()) * base_psd(freq_hz)


class PlacementCache:
    """
    Placements of one model under one PSD, each resolved once with its bare response.

    A server answers many requests at the same few nodes and directions: the placement's
    validation and mode selection and the bare structure's response are the same for all of
    them. Entries are kept least-recently-used first, at most `capacity`; safe to share
    between threads (entries are immutable, the arrays read-only).
    """

    def __init__(self, model: ModalModel, psd: PsdSpec, capacity: int = 256):
        self.model, self.psd, self.capacity = model, psd, capacity
        self.freq_hz = _read_only(default_output_grid(psd))
        """The default output grid [Hz]."""
        self.input_psd = _read_only(psd(self.freq_hz))
        """The base PSD on it [(m/s^2)^2/Hz]."""
        self._entries: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def resolve(self, **placement) -> tuple[Placement, BareResponse]:
        """`resolve_placement` for these fields, and the bare response there."""
        key = placement_key(self.model, **placement)
        with self._lock:
            entry = self._entries.get(key)
            if entry is not None:
                self._entries.move_to_end(key)
                return entry
        where = resolve_placement(self.model, self.psd, **placement)
        bare = bare_transfer(*where.structure, where.damping)
        entry = (where, BareResponse(bare, response_moment(bare, self.psd),
                                     _read_only(_response_psd(bare, self.freq_hz,
                                                              self.input_psd))))
        with self._lock:
            self._entries[key] = entry
            while len(self._entries) > self.capacity:
                self._entries.popitem(last=False)
        return entry


def placement_key(model: ModalModel, *, node_id: int, direction: str, excitation=None,
                  damping=DEFAULT_DAMPING_RATIO, modes: str | Sequence[int] = 'all',
                  method: str = 'modal') -> tuple:
    """
    The placement fields in normal form: what `resolve_placement` depends on, as parsed.

    Two ways of writing one placement ('x' and ' X ', excitation '' and 'x' for a component
    along x, modes '1-3' and '3,2,1') give one key, and a key holds no text a request sent
    (only the validated method name): a cache keyed on it is bounded by the model, not by
    what callers write. Raises the `InputError` `resolve_placement` would.
    """
    axis = parse_axis(direction)
    inputs = parse_excitation(excitation, axis, model.axes)
    require(method in METHODS, 'method', f'be one of {", ".join(METHODS)}', method)
    ratio = as_damping(damping)
    return (int(node_id), axis, inputs.tobytes(), ratio.freq_hz.tobytes(),
            ratio.ratio.tobytes(), mode_choice(model, modes), method)


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def validate_components(model: ModalModel, psd: PsdSpec, *, hard_mounted_frequency_hz,
                        component_mass=None, mass_ratio=None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """
    Check component masses or mass ratios and hard-mounted frequencies.

    Parameters
    ----------
    model : ModalModel
        Gives the total mass [kg] that mass ratios refer to.
    psd : PsdSpec
        Its band [Hz] decides the out-of-band warning.
    hard_mounted_frequency_hz : float or array
        f_c [Hz], finite, positive and within `FC_RANGE_FACTOR` of the model's frequencies.
    component_mass, mass_ratio : float or array, optional
        m_c [kg] or mu [-]: exactly one of the two given and greater than zero (None or 0
        means absent, as ROS fields arrive as zero); mu from `MIN_MASS_RATIO` to
        `MAX_MASS_RATIO`.

    Returns
    -------
    (component_mass, mass_ratio, fc_hz, warnings)
        Float arrays [kg], [-], [Hz] and the warning texts.

    """
    mass_given = not _absent(component_mass)
    ratio_given = not _absent(mass_ratio)
    require(mass_given != ratio_given, 'component_mass or mass_ratio',
            'be given, exactly one of the two greater than zero',
            {'component_mass': component_mass, 'mass_ratio': mass_ratio})
    total = model.total_mass
    if mass_given:
        mass = _finite_positive(component_mass, 'component_mass', '[kg]')
        ratio = mass / total
        if _any(ratio > MAX_MASS_RATIO):
            require(False, 'component_mass',
                    f'be at most {MAX_MASS_RATIO:g} x the structure mass ({total:.4g} kg)',
                    _first(mass, ratio > MAX_MASS_RATIO))
    else:
        ratio = _finite_positive(mass_ratio, 'mass_ratio', '[-]', MAX_MASS_RATIO)
        mass = ratio * total
    if _any(ratio < MIN_MASS_RATIO):
        field, value = (('component_mass', mass) if mass_given else ('mass_ratio', ratio))
        require(False, field, f'be at least {MIN_MASS_RATIO:g} x the structure mass '
                f'({MIN_MASS_RATIO * total:.4g} kg): a lighter component does not load it',
                _first(value, ratio < MIN_MASS_RATIO))
    fc = _finite_positive(hard_mounted_frequency_hz, 'hard_mounted_frequency', '[Hz]')
    f_min, f_max = model.frequency_range_hz
    fc_low, fc_high = f_min / FC_RANGE_FACTOR, f_max * FC_RANGE_FACTOR
    outside_model = (fc < fc_low) | (fc > fc_high)
    if _any(outside_model):
        require(False, 'hard_mounted_frequency',
                f'lie within {FC_RANGE_FACTOR:g} x of the structure modes ({fc_low:.4g} to '
                f'{fc_high:.4g} Hz): the component is rigid or isolated beyond, and double '
                'precision fails', _first(fc, outside_model))
    notes = []
    f_lo, f_hi = psd.band_hz
    outside = (fc < f_lo) | (fc > f_hi)
    if _any(outside):
        notes.append(f'hard_mounted_frequency {_first(fc, outside):g} Hz lies outside the PSD '
                     f"band {f_lo:g}-{f_hi:g} Hz: Miles' estimate is zero there")
    return mass, ratio, fc, notes


def resolve_case(model: ModalModel, psd: PsdSpec, *, hard_mounted_frequency_hz: float,
                 component_mass: float | None = None, mass_ratio: float | None = None,
                 **placement) -> tuple[ComponentCase, list[str]]:
    """
    Validate a one-component request against the model; return the case and its warnings.

    `placement` holds node_id, direction, excitation, damping, modes and method (see
    `resolve_placement`); the component is checked by `validate_components`.
    """
    return component_case(model, psd, resolve_placement(model, psd, **placement),
                          hard_mounted_frequency_hz=hard_mounted_frequency_hz,
                          component_mass=component_mass, mass_ratio=mass_ratio)


def component_case(model: ModalModel, psd: PsdSpec, where: Placement, *,
                   hard_mounted_frequency_hz: float, component_mass: float | None = None,
                   mass_ratio: float | None = None) -> tuple[ComponentCase, list[str]]:
    """One component [kg or -, Hz] at a resolved placement: the case and its warnings."""
    mass, ratio, fc, notes = validate_components(
        model, psd, hard_mounted_frequency_hz=hard_mounted_frequency_hz,
        component_mass=component_mass, mass_ratio=mass_ratio)
    require(mass.ndim == 0 and fc.ndim == 0, 'hard_mounted_frequency and mass',
            'be single numbers for one component', (fc.shape, mass.shape))
    return ComponentCase(where, float(mass), float(ratio), float(fc)), notes


def evaluate_component(model: ModalModel, psd: PsdSpec, *, freq_hz=None,
                       duration_s: float = DEFAULT_DURATION_S,
                       placements: PlacementCache | None = None, **request) -> ComponentLoad:
    """
    Acceleration of a component on the structure under a base random vibration.

    Parameters
    ----------
    model : ModalModel
        The structure's fixed-base modes.
    psd : PsdSpec
        Base acceleration PSD [(m/s^2)^2/Hz].
    freq_hz : (n,) float, optional
        Output grid for the PSD arrays [Hz]; default `default_output_grid`. RMS values never
        depend on it (they are integrated exactly).
    duration_s : float
        Duration for the expected largest peak [s].
    placements : PlacementCache, optional
        Placements of this model and PSD already resolved (a server answering many requests
        keeps one); without it the placement is resolved for this call only.
    **request
        node_id, direction, hard_mounted_frequency_hz, component_mass or mass_ratio,
        excitation, damping, modes, method: see `resolve_case`.

    Returns
    -------
    ComponentLoad

    """
    if placements is None:
        placements = PlacementCache(model, psd, capacity=1)
    require(placements.model is model and placements.psd is psd, 'placements',
            'belong to the model and PSD evaluated', 'a cache of another model or PSD')
    where, bare = placements.resolve(**{k: request.pop(k) for k in PLACEMENT_FIELDS
                                        if k in request})
    case, notes = component_case(model, psd, where, **request)
    fc = case.hard_mounted_frequency_hz
    if freq_hz is None:
        grid, input_psd = placements.freq_hz, placements.input_psd
    else:
        grid = _check_grid(freq_hz)
        input_psd = psd(grid)
    (mean_square, mount_square, second_moment, coupled_freq, component_psd,
     interface_psd) = coupled_response(case, psd, grid, input_psd)
    _require_solvable(case, mean_square=mean_square, second_moment=second_moment,
                      interface_mean_square=mount_square, bare_mean_square=bare.mean_square,
                      coupled_frequencies_hz=coupled_freq)
    crossing_rate = math.sqrt(second_moment / mean_square) if mean_square > 0 else 0.0
    bare_at_fc = bare.psd_at(fc, psd)
    if freq_hz is None:
        bare_psd = bare.psd
    else:
        notes.extend(_grid_resolution_notes(grid, coupled_freq, case.damping, psd))
        bare_psd = _response_psd(bare.transfer, grid, input_psd)
    for note in notes:
        warnings.warn(note, RandvibWarning, stacklevel=2)
    load = ComponentLoad(
        case=case,
        sigma=math.sqrt(mean_square),
        interface_sigma=math.sqrt(mount_square),
        bare_sigma=math.sqrt(bare.mean_square),
        miles_sigma=miles_rms(fc, bare_at_fc, case.damping.quality_factor(fc)),
        zero_crossing_rate_hz=crossing_rate,
        peak_factor=expected_peak_factor(crossing_rate, duration_s),
        duration_s=float(duration_s),
        coupled_frequencies_hz=coupled_freq,
        freq_hz=grid,
        input_psd=input_psd,
        bare_psd=bare_psd,
        interface_psd=interface_psd,
        component_psd=component_psd,
        warnings=tuple(notes),
    )
    _require_solvable(case, miles_sigma=load.miles_sigma, peak_factor=load.peak_factor,
                      bare_psd=load.bare_psd, interface_psd=load.interface_psd,
                      component_psd=load.component_psd)
    return load


def transfers(case: ComponentCase) -> tuple:
    """
    Transfer functions of a case (component, coupled mount, bare mount) and its coupled modes.

    Each transfer is called with frequencies [Hz] and returns (n_inputs, n) complex; the
    component and mount ones are `ModalTransfer` for 'modal' and 'paper' and
    `ReceptanceTransfer` for 'receptance' (see `response_moment`).
    """
    (component, mount), coupled = coupled_transfers(case)
    return component, mount, bare_transfer(*case.placement.structure, case.damping), coupled


def coupled_transfers(case: ComponentCase) -> tuple:
    """
    The component's and its mount's transfers, and the coupled modes.

    The transfers come as one `ModalTransfer` of batch (2, n_inputs) for 'modal' and
    'paper' (see `component_transfer`), as a pair of `ReceptanceTransfer` for 'receptance'.
    """
    where = case.placement
    fc = case.hard_mounted_frequency_hz
    coupled = where.coupled_system.solve(case.component_mass, fc)
    if where.method == 'receptance':
        return tuple(ReceptanceTransfer(where.structure, where.damping, case.component_mass,
                                        fc, part) for part in ('component', 'mount')), coupled
    return component_transfer(coupled, where.damping, where.method, fc), coupled


def coupled_response(case: ComponentCase, psd: PsdSpec, grid: np.ndarray,
                     input_psd: np.ndarray) -> tuple:
    """
    A component's response moments and PSDs.

    Returns the component's and its mount's mean squares [(m/s^2)^2], the component's
    second moment [(m/s^2)^2 Hz^2], the coupled frequencies [Hz] and the component's and
    its mount's PSDs on `grid` [Hz] under `input_psd` [(m/s^2)^2/Hz] there, each summed
    over the uncorrelated inputs. On a PSD of flat segments 'modal' and 'paper' take two
    compiled calls (`flat_psd_response`); otherwise, or when the coupled matrix needs the
    dense solver, the transfers are formed (`coupled_transfers`) and integrated.
    """
    where = case.placement
    if where.method != 'receptance' and psd.is_flat:
        response = flat_psd_response(where.coupled_system, case.damping, where.method,
                                     case.component_mass, case.hard_mounted_frequency_hz,
                                     psd.flat_segments, grid, input_psd)
        if response is not None:
            return response
    pair, coupled = coupled_transfers(case)
    if isinstance(pair, ModalTransfer):               # component and mount as one batch
        moments = spectral_moments(pair, psd, (0, 2)).sum(axis=-1)
        (mean_square, mount_square), second_moment = moments[0].tolist(), float(moments[1, 0])
        component_psd, interface_psd = _response_psd(pair, grid, input_psd)
    else:
        mean_square, mount_square = (response_moment(t, psd) for t in pair)
        second_moment = response_moment(pair[0], psd, order=2)
        component_psd, interface_psd = (_response_psd(t, grid, input_psd) for t in pair)
    return (mean_square, mount_square, second_moment, coupled.frequencies_hz, component_psd,
            interface_psd)


def response_moment(transfer, psd: PsdSpec, order: int = 0) -> float:
    """Int f^order |H|^2 S df [(m/s^2)^2 Hz^order], summed over the uncorrelated inputs."""
    if isinstance(transfer, ReceptanceTransfer):
        return transfer.moment(psd, order)
    return float(spectral_moment(transfer, psd, order).sum())


def _response_psd(transfer, grid: np.ndarray, input_psd: np.ndarray) -> np.ndarray:
    """Sum over the uncorrelated inputs (the last batch axis) of |H|^2 S on the grid."""
    return transfer.power(grid).sum(axis=-2) * input_psd


def _require_solvable(case: ComponentCase, **results) -> None:
    """
    Refuse a case whose results are not finite (or a mean square is negative).

    Inputs that pass every rule can still lie where double precision fails: a hard-mounted
    frequency many decades away from the structure's modes, or a vanishing mass or damping,
    make the coupled eigenproblem or the integrals overflow or cancel. The request is then
    refused, naming its inputs, rather than answered with NaN or infinity.
    """
    for name, value in results.items():
        square = name.endswith('square')
        if type(value) is float:                            # the usual scalar: no numpy
            if math.isfinite(value) and not (square and value < 0):
                continue
        else:
            value = np.asarray(value, dtype=float)
            # A finite sum means every element is finite: NaN and infinity propagate.
            if math.isfinite(np.add.reduce(value, axis=None)) and not (
                    square and value.min() < 0):
                continue
        value = np.atleast_1d(np.asarray(value, dtype=float))
        bad = ~np.isfinite(value) | ((value < 0) if square else False)
        if bad.any():
            where = {'hard_mounted_frequency': case.hard_mounted_frequency_hz,
                     'component_mass': case.component_mass,
                     'damping_ratio': case.damping.ratio.tolist()[:3]}
            raise InputError(f'hard_mounted_frequency, component_mass and damping_ratio must '
                             f'give finite results in double precision, got {show(where)} '
                             f'({name} came out {value[bad][0]:g})')


def _absent(value) -> bool:
    """None or a scalar zero: a field left at its ROS default."""
    if type(value) is float:
        return value == 0.0
    return value is None or (np.ndim(value) == 0 and value == 0)


def _finite_positive(value, field: str, unit: str, upper: float | None = None) -> np.ndarray:
    """`value` as a float array, every element finite, positive (and at most `upper`)."""
    if type(value) is float and math.isfinite(value) and value > 0 and (
            upper is None or value <= upper):
        return np.asarray(value)                      # the usual single number: fast path
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f'{field} must be a number {unit}, got {show(value)}') from None
    ok = np.isfinite(array) & (array > 0)
    if upper is not None:
        ok &= array <= upper
    rule = (f'be in (0, {upper:g}] {unit}' if upper is not None
            else f'be finite and positive {unit}')
    if array.size == 0 or not np.all(ok):
        require(False, field, rule, _first(array, ~ok) if array.size else value)
    return array


def _any(mask) -> bool:
    """Whether a boolean array holds anywhere (a numpy scalar without the reduction)."""
    return bool(mask) if mask.ndim == 0 else bool(mask.any())


def _first(values: np.ndarray, mask: np.ndarray):
    """The first element of `values` where `mask` holds (values itself for a scalar)."""
    values = np.asarray(values)
    return values.item() if values.ndim == 0 else values[np.asarray(mask)][0]


def _check_grid(freq_hz) -> np.ndarray:
    grid = np.asarray(freq_hz, dtype=float)
    require(grid.ndim == 1 and len(grid) >= 2, 'freq_hz', 'hold at least two frequencies',
            grid.shape)
    require(bool(np.all(np.isfinite(grid)) and np.all(grid > 0)), 'freq_hz',
            'be finite and positive [Hz]', grid[~(np.isfinite(grid) & (grid > 0))][:1].tolist())
    require(bool(np.all(np.diff(grid) > 0)), 'freq_hz', 'increase strictly [Hz]', 'a decrease')
    return grid


def _grid_resolution_notes(grid: np.ndarray, coupled_freq: np.ndarray, damping: Damping,
                           psd: PsdSpec) -> list[str]:
    """Warn when a user grid has under two points per half-power width at a resonance."""
    f_lo, f_hi = max(psd.band_hz[0], grid[0]), min(psd.band_hz[1], grid[-1])
    inside = coupled_freq[(coupled_freq >= f_lo) & (coupled_freq <= f_hi)]
    if len(inside) == 0:
        return []
    widths = 2 * damping.at(inside) * inside                   # half-power bandwidths [Hz]
    k = np.clip(np.searchsorted(grid, inside), 1, len(grid) - 1)
    spacing = grid[k] - grid[k - 1]
    coarse = spacing > widths / 2
    if not coarse.any():
        return []
    j = int(np.argmax(spacing / widths))
    return [f'freq_hz spacing {spacing[j]:.3g} Hz near the {inside[j]:.4g} Hz resonance is '
            f'coarser than half its half-power width {widths[j]:.3g} Hz: PSD peaks are '
            'under-resolved (RMS values are exact and unaffected)']


def warm_up() -> None:
    """
    Compile, or load from numba's on-disk cache, every kernel evaluations and sweeps run.

    Evaluations and sweeps of the paper truss on a flat and a sloped PSD, by 'modal' and
    'paper', take each compiled path with the argument types of a real request. The node
    calls it at start-up so that its first request is answered at full speed; `make setup`
    calls it after installing, since compiling everything takes tens of seconds, once per
    installation, and loading it from the cache about half a second.
    """
    from randvib_ros.core.sweep import sweep_component  # sweep imports this module

    model = solve_modes(assemble_truss(paper_truss()), 'warm-up')
    component = dict(node_id=8, direction='x', mass_ratio=1e-3)
    flat = PsdSpec(np.array([1.0, 500.0]), np.ones(2))
    sloped = PsdSpec(np.array([1.0, 20.0, 500.0]), np.array([1.0, 2.0, 2.0]))
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RandvibWarning)
        for psd in (flat, sloped):
            placements = PlacementCache(model, psd, capacity=2)
            for method in ('modal', 'paper'):
                evaluate_component(model, psd, placements=placements, method=method,
                                   hard_mounted_frequency_hz=100.0, **component)
                sweep_component(model, psd, fc_hz=[50.0, 100.0], mu=[1e-3], node_id=8,
                                direction='x', method=method)
