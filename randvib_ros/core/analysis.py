"""One component on one structure: the request, its validation and the full result."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
import warnings

import numpy as np

from randvib_ros.core.coupled import (
    METHODS,
    CoupledModes,
    bare_transfer,
    component_transfer,
    solve_coupled,
)
from randvib_ros.core.damping import DEFAULT_DAMPING_RATIO, Damping, as_damping
from randvib_ros.core.errors import require
from randvib_ros.core.estimates import expected_peak_factor, miles_rms
from randvib_ros.core.excitation import parse_axis, parse_excitation
from randvib_ros.core.modal import ModalModel, ModeSelection, select_modes
from randvib_ros.core.psd import PsdSpec
from randvib_ros.core.spectral import ModalTransfer, spectral_moment

POINTS_PER_OCTAVE = 48
"""Density of the default output frequency grid [1/octave]."""

DEFAULT_DURATION_S = 120.0
"""Test duration for the expected peak [s] (a typical qualification run per axis)."""

MAX_MASS_RATIO = 1.0
"""Largest component-to-structure mass ratio accepted [-]."""


class RandvibWarning(UserWarning):
    """Suspicious but valid input: the result is computed and the reason reported."""


@dataclass(frozen=True)
class ComponentCase:
    """
    A validated component request.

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
    component_mass : float
        m_c [kg].
    mass_ratio : float
        m_c / total structure mass [-].
    hard_mounted_frequency_hz : float
        f_c [Hz].
    damping : Damping
        Modal damping.
    selection : ModeSelection
        Structure modes kept.
    method : str
        'modal' or 'paper' (see `randvib_ros.core.coupled.METHODS`).

    """

    node_id: int
    axis: int
    dof: int
    excitation: np.ndarray
    component_mass: float
    mass_ratio: float
    hard_mounted_frequency_hz: float
    damping: Damping
    selection: ModeSelection
    method: str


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
    def modes_used(self) -> list[int]:
        """1-based structure modes kept."""
        return self.case.selection.numbers


def default_output_grid(psd: PsdSpec) -> np.ndarray:
    """Log-spaced frequencies [Hz] over the PSD band, `POINTS_PER_OCTAVE` per octave."""
    f_lo, f_hi = psd.band_hz
    count = int(math.ceil(POINTS_PER_OCTAVE * math.log2(f_hi / f_lo))) + 1
    return np.geomspace(f_lo, f_hi, count)


def resolve_case(model: ModalModel, psd: PsdSpec, *, node_id: int, direction: str,
                 hard_mounted_frequency_hz: float, component_mass: float | None = None,
                 mass_ratio: float | None = None, excitation=None,
                 damping=DEFAULT_DAMPING_RATIO, modes: str | Sequence[int] = 'all',
                 method: str = 'modal') -> tuple[ComponentCase, list[str]]:
    """
    Validate a request against the model; return the case and its warnings.

    Exactly one of `component_mass` [kg] and `mass_ratio` [-] is given (None or 0 means
    absent, as ROS fields arrive as zero).
    """
    axis = parse_axis(direction)
    dof = model.dof_index(int(node_id), axis)
    inputs = parse_excitation(excitation, axis, model.axes)
    mass_given = component_mass not in (None, 0)
    ratio_given = mass_ratio not in (None, 0)
    require(mass_given != ratio_given, 'component_mass or mass_ratio',
            'be given, exactly one of the two greater than zero',
            {'component_mass': component_mass, 'mass_ratio': mass_ratio})
    total = model.total_mass
    if mass_given:
        require(_finite_positive(component_mass), 'component_mass',
                'be finite and positive [kg]', component_mass)
        mass = float(component_mass)
        ratio = mass / total
        require(ratio <= MAX_MASS_RATIO, 'component_mass',
                f'be at most {MAX_MASS_RATIO:g} x the structure mass ({total:.4g} kg)', mass)
    else:
        require(_finite_positive(mass_ratio) and mass_ratio <= MAX_MASS_RATIO, 'mass_ratio',
                f'be in (0, {MAX_MASS_RATIO:g}] [-]', mass_ratio)
        ratio = float(mass_ratio)
        mass = ratio * total
    require(_finite_positive(hard_mounted_frequency_hz), 'hard_mounted_frequency',
            'be finite and positive [Hz]', hard_mounted_frequency_hz)
    require(method in METHODS, 'method', f'be one of {", ".join(METHODS)}', method)
    fc = float(hard_mounted_frequency_hz)
    case = ComponentCase(
        node_id=int(node_id), axis=axis, dof=dof, excitation=inputs,
        component_mass=mass, mass_ratio=ratio, hard_mounted_frequency_hz=fc,
        damping=as_damping(damping),
        selection=select_modes(model, modes, axis, inputs, psd.band_hz[1]),
        method=method)
    notes = []
    f_lo, f_hi = psd.band_hz
    if not f_lo <= fc <= f_hi:
        notes.append(f'hard_mounted_frequency {fc:g} Hz lies outside the PSD band '
                     f"{f_lo:g}-{f_hi:g} Hz: Miles' estimate is zero there")
    return case, notes


def evaluate_component(model: ModalModel, psd: PsdSpec, *, freq_hz=None,
                       duration_s: float = DEFAULT_DURATION_S, **request) -> ComponentLoad:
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
        Duration for the expected peak [s].
    **request
        node_id, direction, hard_mounted_frequency_hz, component_mass or mass_ratio,
        excitation, damping, modes, method: see `resolve_case`.

    Returns
    -------
    ComponentLoad

    """
    case, notes = resolve_case(model, psd, **request)
    grid = default_output_grid(psd) if freq_hz is None else _check_grid(freq_hz)
    component, mount, bare, coupled = transfers(model, case)
    fc = case.hard_mounted_frequency_hz

    mean_square = spectral_moment(component, psd).sum()
    second_moment = spectral_moment(component, psd, order=2).sum()
    crossing_rate = math.sqrt(second_moment / mean_square) if mean_square > 0 else 0.0
    bare_at_fc = float((np.abs(bare([fc])[:, 0]) ** 2).sum() * psd(fc))
    coupled_freq = coupled.frequencies_hz
    if freq_hz is not None:
        notes.extend(_grid_resolution_notes(grid, coupled_freq, case.damping, psd))
    for note in notes:
        warnings.warn(note, RandvibWarning, stacklevel=2)

    input_psd = psd(grid)
    return ComponentLoad(
        case=case,
        sigma=math.sqrt(mean_square),
        interface_sigma=math.sqrt(spectral_moment(mount, psd).sum()),
        bare_sigma=math.sqrt(spectral_moment(bare, psd).sum()),
        miles_sigma=miles_rms(fc, bare_at_fc, case.damping.quality_factor(fc)),
        zero_crossing_rate_hz=crossing_rate,
        peak_factor=expected_peak_factor(crossing_rate, duration_s),
        duration_s=float(duration_s),
        coupled_frequencies_hz=coupled_freq,
        freq_hz=grid,
        input_psd=input_psd,
        bare_psd=_response_psd(bare, grid, input_psd),
        interface_psd=_response_psd(mount, grid, input_psd),
        component_psd=_response_psd(component, grid, input_psd),
        warnings=tuple(notes),
    )


def transfers(model: ModalModel, case: ComponentCase
              ) -> tuple[ModalTransfer, ModalTransfer, ModalTransfer, CoupledModes]:
    """Component, coupled-mount and bare-mount transfers (per input), and the coupled modes."""
    keep = case.selection.indices
    structure_freq = model.frequencies_hz[keep]
    phi = model.shapes[case.dof, keep]
    participation = model.participation[keep] @ case.excitation.T      # (N, n_inputs)
    rigid = case.excitation[:, case.axis]
    coupled = solve_coupled(structure_freq, phi, participation, rigid, case.component_mass,
                            case.hard_mounted_frequency_hz)
    component, mount = component_transfer(coupled, case.damping, case.method,
                                          case.hard_mounted_frequency_hz)
    bare = bare_transfer(structure_freq, phi, participation, rigid, case.damping)
    return component, mount, bare, coupled


def _response_psd(transfer: ModalTransfer, grid: np.ndarray, input_psd: np.ndarray) -> np.ndarray:
    """Sum over uncorrelated inputs of |H|^2 S on the grid."""
    return (np.abs(transfer(grid)) ** 2).sum(axis=0) * input_psd


def _finite_positive(value) -> bool:
    try:
        return math.isfinite(float(value)) and float(value) > 0
    except (TypeError, ValueError):
        return False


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
