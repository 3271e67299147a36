"""
Design answers from sweeps.

The mass-acceleration curve, the worst mounting point, the connection stiffness to choose,
and a test specification for the component.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import warnings

import numpy as np

from randvib_ros.core.damping import DEFAULT_DAMPING_RATIO
from randvib_ros.core.errors import RandvibWarning, require
from randvib_ros.core.estimates import LightComponentAsymptote, light_component_asymptote
from randvib_ros.core.methods import DEFAULT_METHOD
from randvib_ros.core.modal import ModalModel
from randvib_ros.core.placement import Placement, PlacementSpec, resolve_placement
from randvib_ros.core.psd import OCTAVE_DB, PsdSpec, psd_from_g2
from randvib_ros.core.requests import validate_components
from randvib_ros.core.sweep import (
    ENVELOPE_FC_RTOL,
    Progress,
    SweepCancelled,
    component_mean_squares,
    miles_sigmas,
    refine_maxima,
    sigma_function,
)
from randvib_ros.core.units import DIRECTIONS, STANDARD_GRAVITY

ENVELOPE_POINTS_PER_OCTAVE = 24
"""Density of the f_c grid searched for envelope maxima [1/octave] (refined afterwards)."""


def fc_search_grid(model: ModalModel, psd: PsdSpec, bounds_hz: tuple[float, float] | None = None,
                   points_per_octave: int = ENVELOPE_POINTS_PER_OCTAVE) -> np.ndarray:
    """Log-spaced f_c [Hz] over `bounds_hz` (default: the PSD band), plus the modes inside."""
    f_lo, f_hi = bounds_hz or psd.band_hz
    require(0 < f_lo < f_hi and np.isfinite(f_hi), 'fc bounds',
            'be finite, positive and increasing [Hz]', (f_lo, f_hi))
    note = fc_band_note((f_lo, f_hi), psd)
    if note:
        warnings.warn(note, RandvibWarning, stacklevel=3)
    count = int(np.ceil(points_per_octave * np.log2(f_hi / f_lo))) + 1
    modes = model.frequencies_hz[(model.frequencies_hz > f_lo) & (model.frequencies_hz < f_hi)]
    return np.unique(np.r_[np.geomspace(f_lo, f_hi, count), modes])


def fc_band_note(bounds_hz: tuple[float, float], psd: PsdSpec) -> str:
    """
    The warning for an f_c range [Hz] reaching outside the PSD band, or '' when it does not.

    There the base input is zero: Miles' estimate is zero and only the structure's modes
    inside the band drive the component.
    """
    (f_lo, f_hi), (band_lo, band_hi) = bounds_hz, psd.band_hz
    if band_lo <= f_lo and f_hi <= band_hi:
        return ''
    extent = ('lies outside' if f_hi < band_lo or f_lo > band_hi else 'reaches outside')
    return (f'fc range {f_lo:g}-{f_hi:g} Hz {extent} the PSD band {band_lo:g}-{band_hi:g} Hz: '
            "Miles' estimate is zero there")


@dataclass(frozen=True)
class MassAccelerationCurve:
    """
    Envelope of sigma over f_c against component mass: the structure's mass-acceleration curve.

    Attributes
    ----------
    mu : (n,) float
        Mass ratios [-].
    component_mass : (n,) float
        Masses [kg].
    sigma : (n,) float
        Largest RMS absolute acceleration of the component over f_c [m/s^2].
    fc_hz : (n,) float
        The f_c where it occurs [Hz].
    miles_sigma : float
        Largest Miles estimate over the same f_c range [m/s^2] (independent of mass).
    limit_sigma : float
        The mu -> 0 limit of the envelope [m/s^2]: the component no longer loads the
        structure and is driven through its own spring and dashpot by the bare mount motion
        (the paper's Sec. III.B reading). The 'modal' method's own small-mass values
        approach a slightly different value (0.8 % lower for case A), because uniform modal
        damping of the coupled modes also damps the component's absolute motion within the
        structure's modes.
    limit_fc_hz : float
        Where that limit's maximum lies [Hz].
    asymptote : LightComponentAsymptote or None
        Sec. III.B's single-dominant-mode estimate, for a single input whose dominant mode
        lies within the f_c range (else it says nothing about the range).
    fc_bounds_hz : (float, float)
        The f_c range searched [Hz].

    """

    mu: np.ndarray
    component_mass: np.ndarray
    sigma: np.ndarray
    fc_hz: np.ndarray
    miles_sigma: float
    limit_sigma: float
    limit_fc_hz: float
    asymptote: LightComponentAsymptote | None
    fc_bounds_hz: tuple[float, float]

    @property
    def miles_applies(self) -> bool:
        """Whether the f_c range meets the PSD band, so that Miles' line means something."""
        return self.miles_sigma > 0


def mass_acceleration_curve(model: ModalModel, psd: PsdSpec, placement: PlacementSpec, *,
                            mu=None, component_mass=None,
                            fc_bounds_hz: tuple[float, float] | None = None,
                            progress: Progress | None = None) -> MassAccelerationCurve:
    """
    Envelope of sigma over f_c for each mass, its mu -> 0 limit and Miles' line.

    Parameters
    ----------
    model, psd
        Structure and base input [(m/s^2)^2/Hz].
    placement : PlacementSpec
        Node, direction, excitation, damping, modes and method.
    mu, component_mass : sequence of float
        Mass ratios [-] or masses [kg], exactly one of the two.
    fc_bounds_hz : (float, float), optional
        f_c range searched [Hz]; default the PSD band.
    progress : callable(done, total) -> bool, optional
        Called as the f_c grid is evaluated (see `sweep.component_mean_squares`).

    """
    resolved = resolve_placement(model, psd, placement)
    masses, ratios, _, _ = validate_components(
        model, psd, fc_hz=psd.band_hz[0],
        component_mass=None if component_mass is None else np.atleast_1d(component_mass),
        mu=None if mu is None else np.atleast_1d(mu))
    grid = fc_search_grid(model, psd, fc_bounds_hz)
    # The last row is the mu -> 0 limit: a massless component does not load the structure.
    sigma, fc = envelope_over_fc(resolved, psd, np.r_[masses, 0.0], grid, progress)
    asymptote = dominant_mode_asymptote(model, psd, resolved)
    if asymptote is not None and not grid[0] <= model.frequencies_hz[
            asymptote.mode_number - 1] <= grid[-1]:
        asymptote = None                # a light component tuned to a mode outside the range
    return MassAccelerationCurve(
        mu=ratios, component_mass=masses, sigma=sigma[:-1], fc_hz=fc[:-1],
        miles_sigma=float(miles_sigmas(resolved, psd, grid).max()),
        limit_sigma=float(sigma[-1]), limit_fc_hz=float(fc[-1]), asymptote=asymptote,
        fc_bounds_hz=(float(grid[0]), float(grid[-1])))


def envelope_over_fc(placement: Placement, psd: PsdSpec, component_mass: np.ndarray,
                     fc_grid: np.ndarray, progress: Progress | None = None,
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Max over f_c of sigma [m/s^2] and its f_c [Hz] per mass [kg]: grid, then refinement."""
    sigma_grid = np.sqrt(component_mean_squares(placement, psd, np.repeat(component_mass,
                                                                     len(fc_grid)),
                                                np.tile(fc_grid, len(component_mass)),
                                                progress))
    sigma_of = sigma_function(placement, psd)
    return refine_maxima(sigma_of, component_mass, fc_grid,
                         sigma_grid.reshape(len(component_mass), len(fc_grid)))


def dominant_mode_asymptote(model: ModalModel, psd: PsdSpec,
                            placement: Placement) -> LightComponentAsymptote | None:
    """Sec. III.B's estimate from the mode of largest effective mass along the input."""
    if len(placement.rigid_motion) != 1:
        return None
    keep = placement.selection.indices
    participation = placement.participation[:, 0]
    k = int(np.argmax(participation**2))
    f1 = float(placement.structure_freq_hz[k])
    level = float(psd(f1))
    if level <= 0:
        return None
    return light_component_asymptote(f1, float(placement.mount_shapes[k]), float(participation[k]),
                                     level, float(placement.damping.at(f1)), int(keep[k]) + 1)


@dataclass(frozen=True)
class MountingRank:
    """
    One mounting position's worst case for a given component mass.

    Attributes
    ----------
    node_id : int
        Node.
    direction : str
        Component direction.
    excitation : str
        Base input direction.
    sigma : float
        Envelope over f_c of the component's RMS acceleration [m/s^2].
    fc_hz : float
        Where it lies [Hz].

    """

    node_id: int
    direction: str
    excitation: str
    sigma: float
    fc_hz: float


def rank_mountings(model: ModalModel, psd: PsdSpec, *, mu=None, component_mass=None,
                   excitation: str | None = None, damping=DEFAULT_DAMPING_RATIO,
                   modes: str | Sequence[int] = 'all', method: str = DEFAULT_METHOD,
                   fc_bounds_hz=None, progress: Progress | None = None) -> list[MountingRank]:
    """
    Every free node and direction of the model by its envelope, worst first.

    Parameters
    ----------
    model, psd
        Structure and base input.
    mu, component_mass : float
        The component's mass ratio [-] or mass [kg].
    excitation : str, optional
        Base input direction for every position; default: along each position's direction.
    damping, modes, method
        As in `PlacementSpec`, for every position.
    fc_bounds_hz : (float, float), optional
        f_c range searched [Hz].
    progress : callable(done, total) -> bool, optional
        Called after each position; returning False raises `SweepCancelled`.

    """
    require((mu is None) != (component_mass is None), 'mu or component_mass',
            'be given, exactly one of the two', {'mu': mu, 'component_mass': component_mass})
    masses, _, _, _ = validate_components(model, psd, fc_hz=psd.band_hz[0],
                                          component_mass=component_mass, mu=mu)
    grid = fc_search_grid(model, psd, fc_bounds_hz)
    rows = []
    total = len(model.dof_node_ids)
    for dof_node, axis in zip(model.dof_node_ids, model.dof_axes):
        direction = DIRECTIONS[int(axis)]
        placement = resolve_placement(model, psd, PlacementSpec(
            int(dof_node), direction, excitation or direction, damping, modes, method))
        sigma, fc = envelope_over_fc(placement, psd, np.atleast_1d(masses), grid)
        rows.append(MountingRank(int(dof_node), direction, excitation or direction,
                                 float(sigma[0]), float(fc[0])))
        if progress is not None and progress(len(rows), total) is False:
            raise SweepCancelled(f'ranking cancelled after {len(rows)} of {total} positions')
    return sorted(rows, key=lambda r: r.sigma, reverse=True)


@dataclass(frozen=True)
class Tuning:
    """
    sigma against f_c for one component, what to avoid and what to choose.

    Attributes
    ----------
    fc_hz : (n,) float
        f_c grid searched [Hz].
    sigma : (n,) float
        RMS absolute acceleration of the component [m/s^2].
    allowable : float
        sigma above which an f_c is to be avoided [m/s^2].
    avoid_hz : list of (float, float)
        f_c intervals where sigma exceeds `allowable` [Hz] (ends interpolated on the grid).
    best_fc_hz : float
        f_c of least sigma within the bounds [Hz] (the best choice only when
        `meets_allowable`; `best_on_bound` says when it is a bound of the search).
    best_sigma : float
        That sigma [m/s^2].
    best_stiffness : float
        Connection stiffness k_c = m_c (2 pi f_c)^2 for it [N/m].
    component_mass : float
        m_c [kg].

    """

    fc_hz: np.ndarray
    sigma: np.ndarray
    allowable: float
    avoid_hz: list[tuple[float, float]]
    best_fc_hz: float
    best_sigma: float
    best_stiffness: float
    component_mass: float

    @property
    def fc_bounds_hz(self) -> tuple[float, float]:
        """The f_c range searched [Hz]."""
        return float(self.fc_hz[0]), float(self.fc_hz[-1])

    @property
    def meets_allowable(self) -> bool:
        """Whether some f_c in the range keeps sigma at or below the allowable."""
        return bool(self.best_sigma <= self.allowable)

    @property
    def best_on_bound(self) -> str | None:
        """
        Say 'lower' or 'upper' when the least sigma lies on a bound of the search, else None.

        Sigma then still falls beyond that bound: the range, not the structure, decides the
        answer.
        """
        for name, bound in zip(('lower', 'upper'), self.fc_bounds_hz):
            if abs(self.best_fc_hz / bound - 1) <= ENVELOPE_FC_RTOL:
                return name
        return None


def tune_connection(model: ModalModel, psd: PsdSpec, placement: PlacementSpec, *,
                    fc_bounds_hz: tuple[float, float], mu=None, component_mass=None,
                    allowable: float | None = None) -> Tuning:
    """
    The f_c (connection stiffness) minimising sigma within bounds, and the f_c ranges to avoid.

    Parameters
    ----------
    model, psd
        Structure and base input.
    placement : PlacementSpec
        Node, direction, excitation, damping, modes and method.
    fc_bounds_hz : (float, float)
        Range of f_c the design allows [Hz].
    mu, component_mass : float
        The component's mass ratio [-] or mass [kg].
    allowable : float, optional
        sigma to stay below [m/s^2]; default half the largest sigma in the bounds.

    """
    resolved = resolve_placement(model, psd, placement)
    masses, _, _, _ = validate_components(model, psd, fc_hz=fc_bounds_hz[0],
                                          component_mass=component_mass, mu=mu)
    mass = float(masses)
    grid = fc_search_grid(model, psd, fc_bounds_hz, points_per_octave=48)
    sigma_of = sigma_function(resolved, psd)
    sigma = sigma_of(np.full(len(grid), mass), grid)
    # The minimum of sigma is the maximum of -sigma.
    neg_sigma, best_fc = refine_maxima(lambda m, f: -sigma_of(m, f), np.array([mass]), grid,
                                       -sigma[None, :])
    limit = float(0.5 * sigma.max()) if allowable is None else float(allowable)
    require(limit > 0 and np.isfinite(limit), 'allowable', 'be finite and positive [m/s^2]',
            allowable)
    return Tuning(fc_hz=grid, sigma=sigma, allowable=limit, avoid_hz=_intervals_above(
        grid, sigma, limit), best_fc_hz=float(best_fc[0]), best_sigma=float(-neg_sigma[0]),
        best_stiffness=mass * (2 * np.pi * float(best_fc[0])) ** 2, component_mass=mass)


def _intervals_above(fc: np.ndarray, sigma: np.ndarray, limit: float) -> list[tuple[float, float]]:
    """Intervals of f_c where sigma > limit, ends linearly interpolated in log f_c."""
    above = sigma > limit
    intervals = []
    k = 0
    while k < len(fc):
        if not above[k]:
            k += 1
            continue
        start = k
        while k < len(fc) and above[k]:
            k += 1
        lo = fc[start] if start == 0 else _crossing(fc, sigma, start - 1, limit)
        hi = fc[k - 1] if k == len(fc) else _crossing(fc, sigma, k - 1, limit)
        intervals.append((float(lo), float(hi)))
    return intervals


def _crossing(fc, sigma, k, limit) -> float:
    """f_c between grid points k and k+1 where sigma crosses `limit` (log-linear)."""
    t = (limit - sigma[k]) / (sigma[k + 1] - sigma[k])
    return float(np.exp(np.log(fc[k]) + t * np.log(fc[k + 1] / fc[k])))


TEST_SPEC_BREAKPOINTS = 10
"""Default number of breakpoints of a derived test specification [-]."""

TEST_SPEC_MAX_BREAKPOINTS = 12
"""Most breakpoints a derived test specification may have [-]. Specifications in the GEVS and
NASA-STD-7001 style are tables of a handful of straight log-log segments (GEVS's own
component spectrum has four); a longer table only follows the PSD's ripples."""

TEST_SPEC_MAX_SLOPE_DB_PER_OCTAVE = 25.0
"""Steepest segment of a derived test specification [dB/octave], rising or falling. A shaker
controller equalises the spectrum over analysis lines of finite width and cannot hold a
steeper edge (the -44 dB/oct roll-off of a resonance peak, for one); the specification
widens such a peak instead, which is conservative."""

WORKMANSHIP_FLOOR = psd_from_g2([20.0, 80.0, 500.0, 2000.0], [0.01, 0.04, 0.04, 0.01],
                                'NASA-STD-7001A / GEVS minimum workmanship, 20-2000 Hz')
"""The minimum workmanship random vibration level of components [g^2/Hz]: 0.01 g^2/Hz at
20 Hz, +3 dB/oct to 0.04 g^2/Hz over 80-500 Hz, -3 dB/oct to 0.01 g^2/Hz at 2000 Hz. A
component test under GEVS (GSFC-STD-7000) or NASA-STD-7001 never runs below it; it is zero
outside 20-2000 Hz, where those standards set no level."""


@dataclass(frozen=True)
class DerivedSpec:
    """
    A test specification derived from a PSD, with the rules it follows and what they cost.

    Attributes
    ----------
    spec : PsdSpec
        The breakpoints [Hz] and levels [(m/s^2)^2/Hz], at or above the PSD everywhere.
    covered_mean_square : float
        Mean square of the PSD it envelopes [(m/s^2)^2] (log-log between its samples).
    unlimited_slope_db_per_octave : float
        Steepest slope [dB/octave], signed, of the envelope in as many breakpoints without
        the slope limit: what the limit replaced when it is the steeper.
    max_breakpoints : int
        Most breakpoints asked for [-] (at most `TEST_SPEC_MAX_BREAKPOINTS`).
    max_slope_db_per_octave : float
        Steepest segment allowed [dB/octave].
    floor : PsdSpec or None
        The level the specification never goes below, where it is defined.
    floor_raised_hz : list of (float, float)
        Frequency ranges [Hz] where the floor lies above the PSD.

    """

    spec: PsdSpec
    covered_mean_square: float
    unlimited_slope_db_per_octave: float
    max_breakpoints: int
    max_slope_db_per_octave: float
    floor: PsdSpec | None
    floor_raised_hz: list[tuple[float, float]]

    @property
    def mean_square_ratio(self) -> float:
        """The specification's mean square over the enveloped PSD's [-]: the overtest."""
        return self.spec.mean_square() / self.covered_mean_square

    @property
    def slope_limited(self) -> bool:
        """Whether the slope limit changed the specification."""
        return abs(self.unlimited_slope_db_per_octave) > self.max_slope_db_per_octave * (
            1 + 1e-9)

    @property
    def notes(self) -> list[str]:
        """What the specification gives up to follow its rules, one sentence each."""
        grms = np.sqrt([self.spec.mean_square(), self.covered_mean_square]) / STANDARD_GRAVITY
        notes = [f'enveloping in {len(self.spec.freq_hz)} breakpoints (at most '
                 f'{self.max_breakpoints}) costs {self.mean_square_ratio:.2f} x the mean square '
                 f'of the PSD ({grms[0]:.2f} vs {grms[1]:.2f} grms)']
        if self.floor_raised_hz:
            notes.append(f'raised to the floor where the PSD lies below it: '
                         f'{_ranges_text(self.floor_raised_hz)}')
        if self.slope_limited:
            steepest = self.unlimited_slope_db_per_octave
            notes.append(f'slopes held within +/-{self.max_slope_db_per_octave:g} dB/oct (the '
                         f'envelope without the limit has {steepest:+.1f} dB/oct)')
        return notes


def derive_test_spec(freq_hz: np.ndarray, psd: np.ndarray,
                     breakpoints: int = TEST_SPEC_BREAKPOINTS,
                     floor: PsdSpec | None = WORKMANSHIP_FLOOR,
                     max_slope_db_per_octave: float = TEST_SPEC_MAX_SLOPE_DB_PER_OCTAVE,
                     name: str = 'test spec') -> DerivedSpec:
    """
    A test specification enveloping a PSD by the conventions of GEVS and NASA-STD-7001.

    Parameters
    ----------
    freq_hz : (n,) float
        Increasing frequencies [Hz].
    psd : (n,) float
        Levels to envelope [(m/s^2)^2/Hz], positive (the mount PSD with the component).
    breakpoints : int
        Most breakpoints, from 2 to `TEST_SPEC_MAX_BREAKPOINTS`.
    floor : PsdSpec or None
        Level never gone below where it is non-zero [(m/s^2)^2/Hz]; default
        `WORKMANSHIP_FLOOR`; None for none.
    max_slope_db_per_octave : float
        Steepest segment allowed [dB/octave], positive.
    name : str
        Label of the specification.

    Returns
    -------
    DerivedSpec

    Notes
    -----
    The PSD is first raised to the floor, then to the least function above it whose log-log
    slope stays within the limit (u(x_i) = max_j y_j - n |x_i - x_j| in log-log coordinates,
    n the limit as a power-law exponent, by a forward and a backward pass). Every chord
    between points of such a function has a slope within the limit, so `envelope_spec`
    applied to it gives breakpoints within the limit too. The envelope without the slope
    limit is computed as well, to say what the limit replaced.

    """
    require(2 <= breakpoints <= TEST_SPEC_MAX_BREAKPOINTS, 'test_spec breakpoints',
            f'be from 2 to {TEST_SPEC_MAX_BREAKPOINTS} [-]', breakpoints)
    require(max_slope_db_per_octave > 0, 'max_slope_db_per_octave', 'be positive [dB/oct]',
            max_slope_db_per_octave)
    f = np.asarray(freq_hz, float)
    level = np.asarray(psd, float)
    require(bool(np.all(level > 0)) and len(f) >= 2, 'psd', 'be positive at two or more '
            'frequencies to envelope', level[:3].tolist())
    if floor is not None:                     # the floor's corners enter the grid
        corners = floor.freq_hz[(floor.freq_hz > f[0]) & (floor.freq_hz < f[-1])]
        grid = np.union1d(f, corners)
        level = np.exp(np.interp(np.log(grid), np.log(f), np.log(level)))
        f = grid
    floored = level if floor is None else np.maximum(level, floor(f))
    slopes = envelope_spec(f, floored, breakpoints).slopes_db_per_octave
    spec = envelope_spec(f, _slope_limited(f, floored, max_slope_db_per_octave / OCTAVE_DB),
                         breakpoints, name)
    return DerivedSpec(
        spec=spec, covered_mean_square=PsdSpec(f, level).mean_square(),
        unlimited_slope_db_per_octave=float(slopes[np.argmax(np.abs(slopes))]),
        max_breakpoints=int(breakpoints), max_slope_db_per_octave=float(max_slope_db_per_octave),
        floor=floor, floor_raised_hz=_ranges_where(f, floored > level * (1 + 1e-9)))


def _slope_limited(f: np.ndarray, level: np.ndarray, exponent: float) -> np.ndarray:
    """The least levels at or above `level` whose log-log slope stays within +/-`exponent`."""
    x, y = np.log(f), np.log(level)
    forward, backward = y.copy(), y.copy()
    for k in range(1, len(x)):
        forward[k] = max(y[k], forward[k - 1] - exponent * (x[k] - x[k - 1]))
    for k in range(len(x) - 2, -1, -1):
        backward[k] = max(y[k], backward[k + 1] - exponent * (x[k + 1] - x[k]))
    return np.exp(np.maximum(forward, backward))


def _ranges_where(f: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """The frequency ranges [Hz] of the runs of `mask` (a lone point: a range of one)."""
    ranges = []
    edges = np.flatnonzero(np.diff(np.r_[False, mask, False].astype(int)))
    for start, stop in zip(edges[::2], edges[1::2]):
        ranges.append((float(f[start]), float(f[stop - 1])))
    return ranges


def _ranges_text(ranges: list[tuple[float, float]]) -> str:
    return ', '.join(f'{lo:.4g}-{hi:.4g} Hz' if hi > lo else f'{lo:.4g} Hz' for lo, hi in ranges)


def envelope_spec(freq_hz: np.ndarray, psd: np.ndarray,
                  breakpoints: int = TEST_SPEC_BREAKPOINTS, name: str = 'test spec') -> PsdSpec:
    """
    A few log-log breakpoints that envelope a PSD: a table a test lab can run.

    Parameters
    ----------
    freq_hz : (n,) float
        Increasing frequencies [Hz].
    psd : (n,) float
        Levels to envelope [(m/s^2)^2/Hz], positive.
    breakpoints : int
        Most breakpoints of the result (at least 2), band ends included.
    name : str
        Label of the result.

    Returns
    -------
    PsdSpec
        Straight lines on log-log axes, at or above `psd` at every given frequency: the one
        of least mean square (grms^2) of two candidates.

    Notes
    -----
    Candidate 1, through some of the given points: a chord from point i to point j
    (log-log) lies above every point between them exactly when its slope is at least the
    slope from i to each of them, so the admissible chords follow from a running maximum of
    slopes; among paths of admissible chords from the first to the last point with at most
    `breakpoints - 1` chords, dynamic programming picks the one of least area (each chord's
    mean square is exact for a power-law segment). Such a path may not exist when the PSD
    has many local peaks. Candidate 2, always there: the upper convex hull of the points in
    log-log coordinates, simplified edge by edge (removing an edge extends its two
    neighbours until they meet, or to the band end, which stays above the hull), the edge
    whose removal adds the least mean square first.

    """
    require(breakpoints >= 2, 'breakpoints', 'be at least 2', breakpoints)
    f = np.asarray(freq_hz, float)
    level = np.asarray(psd, float)
    require(bool(np.all(level > 0)) and len(f) >= 2, 'psd', 'be positive at two or more '
            'frequencies to envelope', level[:3].tolist())
    options = [_concave_envelope(f, level, breakpoints), _chord_envelope(f, level, breakpoints)]
    freq, levels = min((o for o in options if o is not None),
                       key=lambda o: PsdSpec(*o).mean_square())
    return PsdSpec(freq, levels, name)


def _chord_envelope(f: np.ndarray, level: np.ndarray, breakpoints: int):
    """Least-area envelope through given points, or None when none has few enough chords."""
    x, y = np.log(f), np.log(level)
    n = len(x)
    dx = x[None, :] - x[:, None]
    with np.errstate(divide='ignore', invalid='ignore'):
        slope = (y[None, :] - y[:, None]) / dx
        upper = np.where(dx > 0, slope, -np.inf)
        steepest = np.maximum.accumulate(upper, axis=1)        # max slope from i up to j
        admissible = (dx > 0) & (upper >= np.roll(steepest, 1, axis=1) * (1 - 1e-12)
                                 - 1e-12)
        admissible[np.arange(n - 1), np.arange(1, n)] = True       # neighbours always are
        # Mean square of the power-law chord from i to j: S_i f_i (r^(n+1) - 1) / (n + 1).
        power = slope + 1
        area = np.where(np.abs(power) < 1e-9, level[:, None] * f[:, None] * dx,
                        level[:, None] * f[:, None] * np.expm1(power * dx) / power)
    cost = np.where(admissible, area, np.inf)
    reach = np.full(n, np.inf)                 # least area to each point with k chords
    reach[0] = 0.0
    parents, totals = [], []
    for _ in range(breakpoints - 1):
        candidates = reach[:, None] + cost
        parent = np.argmin(candidates, axis=0)
        reach = candidates[parent, np.arange(n)]
        parents.append(parent)
        totals.append(reach[-1])
    if not np.isfinite(min(totals)):
        return None
    chords = int(np.argmin(totals))
    path = [n - 1]
    for parent in reversed(parents[:chords + 1]):
        path.append(int(parent[path[-1]]))
    path = path[::-1]
    return f[path], level[path]


def _concave_envelope(f: np.ndarray, level: np.ndarray, breakpoints: int):
    """The log-log upper convex hull, simplified edge by edge to `breakpoints` vertices."""
    x, y = np.log(f), np.log(level)
    hull: list[int] = []
    for k in range(len(x)):                                  # monotone chain, upper hull
        while len(hull) >= 2 and _cross(x, y, hull[-2], hull[-1], k) >= 0:
            hull.pop()
        hull.append(k)
    vx, vy = x[hull], y[hull]
    while len(vx) > breakpoints:
        candidates = [_remove_edge(vx, vy, i) for i in range(len(vx) - 1)]
        candidates = [c for c in candidates if c is not None]
        vx, vy = min(candidates, key=lambda c: _mean_square(*c))
    freq = np.exp(vx)
    freq[[0, -1]] = f[[0, -1]]                # exactly the band ends, not exp(log(f))
    return freq, np.exp(vy)


def _cross(x, y, a, b, c) -> float:
    return (x[b] - x[a]) * (y[c] - y[a]) - (y[b] - y[a]) * (x[c] - x[a])


def _remove_edge(vx: np.ndarray, vy: np.ndarray, i: int):
    """Vertices without edge (i, i+1): its neighbours extended to meet, or to the band end."""
    n = len(vx)

    def line(a, b):
        slope = (vy[b] - vy[a]) / (vx[b] - vx[a])
        return slope, vy[a] - slope * vx[a]

    if i == 0:
        if n < 3:
            return None
        slope, icpt = line(1, 2)
        return np.r_[vx[0], vx[2:]], np.r_[slope * vx[0] + icpt, vy[2:]]
    if i == n - 2:
        slope, icpt = line(n - 3, n - 2)
        return np.r_[vx[:-2], vx[-1]], np.r_[vy[:-2], slope * vx[-1] + icpt]
    (s1, c1), (s2, c2) = line(i - 1, i), line(i + 1, i + 2)
    if s1 <= s2:
        return None
    xm = (c2 - c1) / (s1 - s2)
    if not vx[i] <= xm <= vx[i + 1]:      # nearly parallel neighbours: rounding, not a corner
        return None
    return np.r_[vx[:i], xm, vx[i + 2:]], np.r_[vy[:i], s1 * xm + c1, vy[i + 2:]]


def _mean_square(vx: np.ndarray, vy: np.ndarray) -> float:
    return PsdSpec(np.exp(vx), np.exp(vy)).mean_square()
