"""
Sweeps over the component's hard-mounted frequency and mass, evaluated in batches.

Every (f_c, m_c) point of a placement is independent, so points are evaluated many at once:
the coupled eigenproblems of a chunk by the compiled secular-equation solver, their exact
integrals by one batched closed form, or, for the 'receptance' method, one array expression
on a shared quadrature grid (each method's `mean_squares`). Chunks are sized to a memory
budget, so any sweep runs in bounded memory, run on every core, and a progress callback
between chunks can cancel.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
import os
import warnings

import numpy as np

from randvib_ros.core.assembly import MAX_ASSEMBLY_COMPONENTS, Companions, assembly_of
from randvib_ros.core.coupled import bare_transfer
from randvib_ros.core.damping import quality_factor
from randvib_ros.core.errors import InputError, RandvibError, RandvibWarning, require
from randvib_ros.core.estimates import miles_rms
from randvib_ros.core.methods import method_named
from randvib_ros.core.methods.protocol import BatchMeanSquares
from randvib_ros.core.modal import ModalModel
from randvib_ros.core.placement import Placement, PlacementSpec, resolve_placement
from randvib_ros.core.psd import PsdSpec
from randvib_ros.core.requests import (
    ComponentCase,
    ComponentSpec,
    component_case,
    validate_components,
)

CHUNK_BYTES = 64 << 20
"""Working memory the chunks of points in flight may use together [bytes]."""

WORKERS = os.cpu_count() or 1
"""Threads evaluating chunks at once [-]."""

GRID_BYTES_PER_POINT = 80
"""Memory a sweep's grid takes beyond its chunks [bytes per point]: masses, frequencies, mean
squares, sigma, Miles' estimate, and their copies in the result message."""

MIN_POINTS_PER_WORKER = 64
"""Fewest points worth a thread of their own [-]; smaller sweeps run in the caller's thread."""

ENVELOPE_FC_RTOL = 1e-3
"""Relative accuracy of the f_c located for each envelope maximum [-]."""

ENVELOPE_CANDIDATES = 3
"""Local maxima of the grid refined per mass, largest first [-]."""

COMPANION_BYTES_PER_POINT = 1 << 10
"""Working memory of a point swept beside companions [bytes]: its own coupled solve, done
one point at a time."""

Progress = Callable[[int, int], bool]


class SweepCancelled(RandvibError):
    """Raised inside a sweep when its progress callback asks to stop."""


@dataclass(frozen=True)
class SweepGrid:
    """
    sigma over a grid of f_c x mu for one placement, with its refined envelope.

    Attributes
    ----------
    fc_hz : (n_fc,) float
        Hard-mounted frequencies [Hz].
    mu : (n_mu,) float
        Mass ratios [-].
    component_mass : (n_mu,) float
        Component masses [kg].
    sigma : (n_mu, n_fc) float
        RMS absolute acceleration of the component [m/s^2].
    miles_sigma : (n_mu, n_fc) float
        Miles' estimate on the bare mount PSD [m/s^2] (the same for every mass).
    envelope_sigma : (n_mu,) float
        Largest sigma over f_c within the grid's range, per mass [m/s^2], located by local
        refinement to `ENVELOPE_FC_RTOL`, not on the grid.
    envelope_fc_hz : (n_mu,) float
        f_c of that maximum [Hz].
    modes_used : list of int
        1-based structure modes kept.
    method : str
        Method name.

    """

    fc_hz: np.ndarray
    mu: np.ndarray
    component_mass: np.ndarray
    sigma: np.ndarray
    miles_sigma: np.ndarray
    envelope_sigma: np.ndarray
    envelope_fc_hz: np.ndarray
    modes_used: list[int]
    method: str


def component_mean_squares(placement: Placement, psd: PsdSpec, component_mass, fc_hz,
                           progress: Progress | None = None,
                           companions: Companions | None = None) -> np.ndarray:
    """
    Mean squares of the component's absolute acceleration [(m/s^2)^2] for many components.

    Parameters
    ----------
    placement : Placement
        Node, direction, inputs, modes, damping and method.
    psd : PsdSpec
        Base input [(m/s^2)^2/Hz].
    component_mass, fc_hz : (P,) float
        m_c [kg] and f_c [Hz] of each point (validated by the caller). A zero mass gives the
        mu -> 0 limit (the component does not load the structure).
    progress : callable(done, total) -> bool, optional
        Called after each chunk; returning False raises `SweepCancelled`.
    companions : Companions, optional
        Components that stay attached meanwhile (positive masses only, then).

    Returns
    -------
    (P,) float

    """
    mass = np.atleast_1d(np.asarray(component_mass, float))
    fc = np.atleast_1d(np.asarray(fc_hz, float))
    out = np.empty(len(mass))
    method = method_named(placement.method)
    if companions is None:
        batch = method.mean_squares(placement, psd, mass, fc)
    else:
        batch = BatchMeanSquares(
            lambda m, f: companions.mean_squares(method, placement.damping, psd, m, f),
            COMPANION_BYTES_PER_POINT)
    per_point = batch.bytes_per_point
    workers = max(1, min(WORKERS, len(mass) // MIN_POINTS_PER_WORKER))
    chunk = max(1, min(CHUNK_BYTES // (per_point * workers), -(-len(mass) // workers)))
    parts = [slice(start, start + chunk) for start in range(0, len(mass), chunk)]

    def run(part: slice) -> None:
        out[part] = batch.evaluate(mass[part], fc[part])

    def report(part: slice) -> None:
        done = min(part.stop, len(mass))
        if progress is not None and progress(done, len(mass)) is False:
            raise SweepCancelled(f'sweep cancelled after {done} of {len(mass)} points')

    if workers == 1:
        for part in parts:
            run(part)
            report(part)
        return out
    # numpy and the compiled kernel release the GIL, so chunks run on every core; at most
    # `workers` chunks are in flight, which keeps the working memory within CHUNK_BYTES.
    with ThreadPoolExecutor(workers) as pool:
        pending = deque()

        def finish_oldest() -> None:
            part, future = pending.popleft()
            future.result()
            report(part)

        try:
            for part in parts:
                pending.append((part, pool.submit(run, part)))
                if len(pending) >= workers:
                    finish_oldest()
            while pending:
                finish_oldest()
        finally:
            for _, future in pending:
                future.cancel()
    return out


def miles_sigmas(placement: Placement, psd: PsdSpec, fc_hz) -> np.ndarray:
    """
    Miles' equation with the bare mount PSD at each f_c and Q = 1 / (2 zeta) [m/s^2].

    Summed over uncorrelated inputs; zero outside the PSD band.
    """
    fc = np.atleast_1d(np.asarray(fc_hz, float))
    bare = bare_transfer(*placement.structure, placement.damping)
    s_yc = bare.power(fc).sum(axis=0) * psd(fc)
    q = quality_factor(placement.damping.at(fc))
    return np.array([miles_rms(f, s, qf) for f, s, qf in zip(fc, s_yc, q)])


def sigma_function(placement: Placement, psd: PsdSpec,
                   companions: Companions | None = None) -> Callable:
    """sigma(component_mass [kg], fc_hz [Hz]) -> [m/s^2] for arrays of points, batched."""
    def sigma(component_mass, fc_hz):
        return np.sqrt(component_mean_squares(placement, psd, component_mass, fc_hz,
                                              companions=companions))
    return sigma


def refine_maxima(sigma_of: Callable, component_mass: np.ndarray, fc_grid: np.ndarray,
                  sigma_grid: np.ndarray,
                  rtol_fc: float = ENVELOPE_FC_RTOL) -> tuple[np.ndarray, np.ndarray]:
    """
    Locate max over f_c of sigma for each mass, starting from a grid and zooming in.

    Parameters
    ----------
    sigma_of : callable(component_mass, fc_hz) -> values
        The function maximised, for arrays of points (e.g. `sigma_function`).
    component_mass : (n_mu,) float
        Masses [kg] (zero: the mu -> 0 limit).
    fc_grid : (n_fc,) float
        Increasing f_c grid [Hz].
    sigma_grid : (n_mu, n_fc) float
        sigma on that grid [m/s^2].
    rtol_fc : float
        Bracket width at which to stop, relative to f_c [-].

    Returns
    -------
    (sigma, fc_hz) : (n_mu,) float each
        The maxima [m/s^2] and where they lie [Hz]; never below the grid's maximum.

    Notes
    -----
    Each of the `ENVELOPE_CANDIDATES` largest local maxima of a row is bracketed by its grid
    neighbours; nine log-spaced points across every bracket are evaluated in one batch and
    the bracket shrinks to the neighbours of the best, until it is narrower than `rtol_fc`.

    """
    best_sigma = sigma_grid.max(axis=1)
    best_fc = fc_grid[np.argmax(sigma_grid, axis=1)]
    if len(fc_grid) < 2:
        return best_sigma, best_fc
    rows, lo, hi = [], [], []
    padded = np.pad(sigma_grid, ((0, 0), (1, 1)), constant_values=-np.inf)
    for i, row in enumerate(sigma_grid):
        peaks = np.flatnonzero((row >= padded[i, :-2]) & (row >= padded[i, 2:]))
        for k in peaks[np.argsort(row[peaks])[::-1][:ENVELOPE_CANDIDATES]]:
            rows.append(i)
            lo.append(fc_grid[max(k - 1, 0)])
            hi.append(fc_grid[min(k + 1, len(fc_grid) - 1)])
    rows, lo, hi = np.array(rows), np.array(lo), np.array(hi)
    while len(rows):
        points = np.geomspace(lo, hi, 9, axis=1)                         # (C, 9)
        sigma = sigma_of(np.repeat(component_mass[rows], 9), points.ravel())
        sigma = sigma.reshape(points.shape)
        k = np.argmax(sigma, axis=1)
        at = np.arange(len(rows))
        for i, s, f in zip(rows, sigma[at, k], points[at, k]):
            if s > best_sigma[i]:
                best_sigma[i], best_fc[i] = s, f
        lo, hi = points[at, np.maximum(k - 1, 0)], points[at, np.minimum(k + 1, 8)]
        open_ = hi / lo - 1 > rtol_fc
        rows, lo, hi = rows[open_], lo[open_], hi[open_]
    return best_sigma, best_fc


def sweep_memory_bytes(points: int) -> int:
    """Working memory a sweep of `points` grid points needs, at most [bytes]."""
    return CHUNK_BYTES + GRID_BYTES_PER_POINT * int(points)


def check_sweep_size(n_fc: int, n_mu: int, max_points: int | None = None,
                     max_memory_bytes: int | None = None) -> None:
    """
    Refuse a grid of `n_fc` x `n_mu` points over `max_points` or `max_memory_bytes` [B].

    Takes only the counts, so a caller holding a request can check it before it converts
    (allocates) any of the request's arrays.
    """
    if max_points is not None:
        require(n_fc * n_mu <= max_points, 'sweep', f'have at most {max_points} points '
                '(fc_hz x mu)', f'{n_fc * n_mu} ({n_fc} x {n_mu})')
    if max_memory_bytes is not None:
        need = sweep_memory_bytes(n_fc * n_mu)
        require(need <= max_memory_bytes, 'sweep', f'need at most {max_memory_bytes} B of '
                'memory (max_sweep_memory)', f'{need} B for {n_fc * n_mu} points')


def sweep_component(model: ModalModel, psd: PsdSpec, placement: PlacementSpec, *,
                    fc_hz: Sequence[float], mu: Sequence[float] | None = None,
                    component_mass: Sequence[float] | None = None,
                    progress: Progress | None = None, max_points: int | None = None,
                    max_memory_bytes: int | None = None,
                    companions: Sequence[tuple[PlacementSpec, ComponentSpec]] = ()
                    ) -> SweepGrid:
    """
    Evaluate every (f_c, mu) pair of a grid, and each mass's envelope over f_c.

    Parameters
    ----------
    model, psd, placement
        As for `randvib_ros.core.analysis.evaluate_component`.
    fc_hz : sequence of float
        Hard-mounted frequencies [Hz].
    mu, component_mass : sequence of float
        Mass ratios [-] or masses [kg]: exactly one of the two.
    progress : callable(done, total) -> bool, optional
        Called after each chunk of the grid; returning False cancels (`SweepCancelled`).
    max_points : int, optional
        Largest grid accepted (f_c count x mass count); a larger one is refused before any
        work, with the limit in the message.
    max_memory_bytes : int, optional
        Most working memory a sweep may need (`sweep_memory_bytes`) [bytes]; a grid that
        needs more is refused the same way.
    companions : sequence of (PlacementSpec, ComponentSpec)
        Components that stay on the structure while this one is swept (an assembly, as
        `randvib_ros.core.analysis.evaluate_assembly` takes it, the swept one first).

    """
    check_sweep_size(np.size(fc_hz), np.size(mu if mu is not None else component_mass),
                     max_points, max_memory_bytes)
    resolved = resolve_placement(model, psd, placement)
    if (mu is None) == (component_mass is None):
        raise InputError('mu or component_mass must be given, exactly one of the two, got '
                         f'{"both" if mu is not None else "neither"}')
    masses, ratios, fc, notes = validate_components(
        model, psd, fc_hz=np.atleast_1d(np.asarray(fc_hz, float)),
        component_mass=None if component_mass is None else np.atleast_1d(component_mass),
        mu=None if mu is None else np.atleast_1d(mu))
    others = None
    if companions:
        resolved, others, companion_notes = _with_companions(model, psd, resolved, companions,
                                                             masses[0], fc[0])
        notes = notes + companion_notes
    _warn(notes)
    order = np.argsort(fc)
    grid_mass = np.repeat(masses, len(fc))
    grid_fc = np.tile(fc, len(masses))
    sigma = np.sqrt(component_mean_squares(resolved, psd, grid_mass, grid_fc, progress,
                                           others))
    sigma = sigma.reshape(len(masses), len(fc))
    envelope, envelope_fc = refine_maxima(sigma_function(resolved, psd, others), masses,
                                          fc[order], sigma[:, order])
    miles = np.broadcast_to(miles_sigmas(resolved, psd, fc), sigma.shape).copy()
    _require_finite(fc, ratios, sigma=sigma, miles_sigma=miles, envelope_sigma=envelope[:, None],
                    envelope_fc_hz=envelope_fc[:, None])
    return SweepGrid(fc_hz=fc, mu=ratios, component_mass=masses, sigma=sigma,
                     miles_sigma=miles, envelope_sigma=envelope, envelope_fc_hz=envelope_fc,
                     modes_used=resolved.selection.numbers, method=resolved.method)


def _with_companions(model: ModalModel, psd: PsdSpec, swept: Placement,
                     companions: Sequence[tuple[PlacementSpec, ComponentSpec]],
                     mass: float, fc: float) -> tuple[Placement, Companions, list[str]]:
    """
    The swept placement on the assembly's modes, the companions, and their warnings.

    `mass` [kg] and `fc` [Hz] stand for the swept component while the assembly is checked.
    """
    require(len(companions) < MAX_ASSEMBLY_COMPONENTS, 'companions',
            f'number at most {MAX_ASSEMBLY_COMPONENTS - 1}', len(companions))
    checked = [component_case(model, psd, resolve_placement(model, psd, placement), component)
               for placement, component in companions]
    cases, system = assembly_of([ComponentCase(swept, float(mass), float(mass) /
                                               model.total_mass, float(fc))]
                                + [case for case, _ in checked], model)
    notes = [note for _, case_notes in checked for note in case_notes]
    return cases[0].placement, Companions(
        system, np.array([case.component_mass for case in cases[1:]]),
        np.array([case.fc_hz for case in cases[1:]])), notes


def _require_finite(fc: np.ndarray, mu: np.ndarray, **results: np.ndarray) -> None:
    """
    Refuse a sweep with a non-finite result (n_mu, n_fc or 1), naming its first such point.

    Inputs that pass every rule can still lie where double precision fails (f_c many decades
    from the structure's modes, a vanishing mass): see `analysis._require_solvable`.
    """
    for name, values in results.items():
        bad = ~np.isfinite(values)
        if bad.any():
            i, k = np.argwhere(bad)[0]
            point = fc[k] if values.shape[1] == len(fc) else fc
            raise InputError(f'fc_hz and mu must give finite results in double precision, got '
                             f'{name} {values[i, k]:g} at fc_hz {_show_points(point)} Hz, '
                             f'mu {mu[i]:g}')


def _show_points(values) -> str:
    values = np.atleast_1d(values)
    return f'{values[0]:g}' if len(values) == 1 else f'{values.min():g}..{values.max():g}'


def _warn(notes: list[str]) -> None:
    for note in notes:
        warnings.warn(note, RandvibWarning, stacklevel=3)
