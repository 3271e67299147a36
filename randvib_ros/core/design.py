"""
Design answers from sweeps.

The mass-acceleration curve, the worst mounting point, the connection stiffness to choose,
and a test specification for the component.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from randvib_ros.core.analysis import Placement, resolve_placement, validate_components
from randvib_ros.core.errors import require
from randvib_ros.core.estimates import LightComponentAsymptote, light_component_asymptote
from randvib_ros.core.modal import ModalModel
from randvib_ros.core.psd import PsdSpec
from randvib_ros.core.sweep import (
    Progress,
    SweepCancelled,
    component_mean_squares,
    miles_sigmas,
    refine_maxima,
    sigma_function,
)
from randvib_ros.core.units import DIRECTIONS

ENVELOPE_POINTS_PER_OCTAVE = 24
"""Density of the f_c grid searched for envelope maxima [1/octave] (refined afterwards)."""


def fc_search_grid(model: ModalModel, psd: PsdSpec, bounds_hz: tuple[float, float] | None = None,
                   points_per_octave: int = ENVELOPE_POINTS_PER_OCTAVE) -> np.ndarray:
    """Log-spaced f_c [Hz] over `bounds_hz` (default: the PSD band), plus the modes inside."""
    f_lo, f_hi = bounds_hz or psd.band_hz
    require(0 < f_lo < f_hi and np.isfinite(f_hi), 'fc bounds',
            'be finite, positive and increasing [Hz]', (f_lo, f_hi))
    count = int(np.ceil(points_per_octave * np.log2(f_hi / f_lo))) + 1
    modes = model.frequencies_hz[(model.frequencies_hz > f_lo) & (model.frequencies_hz < f_hi)]
    return np.unique(np.r_[np.geomspace(f_lo, f_hi, count), modes])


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
        Sec. III.B's single-dominant-mode estimate, for a single input.

    """

    mu: np.ndarray
    component_mass: np.ndarray
    sigma: np.ndarray
    fc_hz: np.ndarray
    miles_sigma: float
    limit_sigma: float
    limit_fc_hz: float
    asymptote: LightComponentAsymptote | None


def mass_acceleration_curve(model: ModalModel, psd: PsdSpec, *, mu=None, component_mass=None,
                            fc_bounds_hz: tuple[float, float] | None = None,
                            progress: Progress | None = None,
                            **placement) -> MassAccelerationCurve:
    """
    Envelope of sigma over f_c for each mass, its mu -> 0 limit and Miles' line.

    Parameters
    ----------
    model, psd
        Structure and base input [(m/s^2)^2/Hz].
    mu, component_mass : sequence of float
        Mass ratios [-] or masses [kg], exactly one of the two.
    fc_bounds_hz : (float, float), optional
        f_c range searched [Hz]; default the PSD band.
    progress : callable(done, total) -> bool, optional
        Called as the f_c grid is evaluated (see `sweep.component_mean_squares`).
    **placement
        node_id, direction, excitation, damping, modes, method.

    """
    where = resolve_placement(model, psd, **placement)
    masses, ratios, _, _ = validate_components(
        model, psd, hard_mounted_frequency_hz=psd.band_hz[0],
        component_mass=None if component_mass is None else np.atleast_1d(component_mass),
        mass_ratio=None if mu is None else np.atleast_1d(mu))
    grid = fc_search_grid(model, psd, fc_bounds_hz)
    # The last row is the mu -> 0 limit: a massless component does not load the structure.
    sigma, fc = envelope_over_fc(where, psd, np.r_[masses, 0.0], grid, progress)
    return MassAccelerationCurve(
        mu=ratios, component_mass=masses, sigma=sigma[:-1], fc_hz=fc[:-1],
        miles_sigma=float(miles_sigmas(where, psd, grid).max()),
        limit_sigma=float(sigma[-1]), limit_fc_hz=float(fc[-1]),
        asymptote=dominant_mode_asymptote(model, psd, where))


def envelope_over_fc(where: Placement, psd: PsdSpec, component_mass: np.ndarray,
                     fc_grid: np.ndarray, progress: Progress | None = None,
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Max over f_c of sigma [m/s^2] and its f_c [Hz] per mass [kg]: grid, then refinement."""
    sigma_grid = np.sqrt(component_mean_squares(where, psd, np.repeat(component_mass,
                                                                     len(fc_grid)),
                                                np.tile(fc_grid, len(component_mass)),
                                                progress))
    sigma_of = sigma_function(where, psd)
    return refine_maxima(sigma_of, component_mass, fc_grid,
                         sigma_grid.reshape(len(component_mass), len(fc_grid)))


def dominant_mode_asymptote(model: ModalModel, psd: PsdSpec,
                            where: Placement) -> LightComponentAsymptote | None:
    """Sec. III.B's estimate from the mode of largest effective mass along the input."""
    if len(where.rigid_motion) != 1:
        return None
    keep = where.selection.indices
    participation = where.participation[:, 0]
    k = int(np.argmax(participation**2))
    f1 = float(where.structure_freq_hz[k])
    level = float(psd(f1))
    if level <= 0:
        return None
    return light_component_asymptote(f1, float(where.mount_shapes[k]), float(participation[k]),
                                     level, float(where.damping.at(f1)), int(keep[k]) + 1)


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
                   excitation: str | None = None, fc_bounds_hz=None,
                   progress: Progress | None = None, **options) -> list[MountingRank]:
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
    fc_bounds_hz : (float, float), optional
        f_c range searched [Hz].
    progress : callable(done, total) -> bool, optional
        Called after each position; returning False raises `SweepCancelled`.
    **options
        damping, modes, method.

    """
    require((mu is None) != (component_mass is None), 'mu or component_mass',
            'be given, exactly one of the two', {'mu': mu, 'component_mass': component_mass})
    masses, _, _, _ = validate_components(model, psd, hard_mounted_frequency_hz=psd.band_hz[0],
                                          component_mass=component_mass, mass_ratio=mu)
    grid = fc_search_grid(model, psd, fc_bounds_hz)
    rows = []
    total = len(model.dof_node_ids)
    for dof_node, axis in zip(model.dof_node_ids, model.dof_axes):
        direction = DIRECTIONS[int(axis)]
        where = resolve_placement(model, psd, node_id=int(dof_node), direction=direction,
                                  excitation=excitation or direction, **options)
        sigma, fc = envelope_over_fc(where, psd, np.atleast_1d(masses), grid)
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
        f_c of least sigma within the bounds [Hz].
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


def tune_connection(model: ModalModel, psd: PsdSpec, *, fc_bounds_hz: tuple[float, float],
                    mu=None, component_mass=None, allowable: float | None = None,
                    **placement) -> Tuning:
    """
    The f_c (connection stiffness) minimising sigma within bounds, and the f_c ranges to avoid.

    Parameters
    ----------
    model, psd
        Structure and base input.
    fc_bounds_hz : (float, float)
        Range of f_c the design allows [Hz].
    mu, component_mass : float
        The component's mass ratio [-] or mass [kg].
    allowable : float, optional
        sigma to stay below [m/s^2]; default half the largest sigma in the bounds.
    **placement
        node_id, direction, excitation, damping, modes, method.

    """
    where = resolve_placement(model, psd, **placement)
    masses, _, _, _ = validate_components(model, psd, hard_mounted_frequency_hz=fc_bounds_hz[0],
                                          component_mass=component_mass, mass_ratio=mu)
    mass = float(masses)
    grid = fc_search_grid(model, psd, fc_bounds_hz, points_per_octave=48)
    sigma_of = sigma_function(where, psd)
    sigma = sigma_of(np.full(len(grid), mass), grid)
    # The minimum of sigma is the maximum of -sigma.
    neg_sigma, best_fc = refine_maxima(lambda m, f: -sigma_of(m, f), np.array([mass]), grid,
                                       -sigma[None, :])
    limit = 0.5 * sigma.max() if allowable is None else float(allowable)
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
    return np.r_[vx[:i], xm, vx[i + 2:]], np.r_[vy[:i], s1 * xm + c1, vy[i + 2:]]


def _mean_square(vx: np.ndarray, vy: np.ndarray) -> float:
    return PsdSpec(np.exp(vx), np.exp(vy)).mean_square()
