"""Fixed-base modes of a secondary structure, participation factors and mode selection."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg

from randvib_ros.core.errors import InputError, ModelError, show
from randvib_ros.core.truss import FeModel
from randvib_ros.core.units import DIRECTIONS

AUTO_SELECTION_FRACTION = 0.01
"""The paper's rule: keep modes whose effective mass exceeds 1 % of the total mass [-]."""

MAX_MODE_NUMBERS = 1_000_000
"""Most mode numbers a mode list may expand to [-] (a range like '1-1000000000' is refused
before it is expanded, so a request cannot make the node allocate gigabytes)."""


@dataclass(frozen=True)
class ModalModel:
    """
    Fixed-base modal model of a secondary structure: everything the coupled method needs.

    Attributes
    ----------
    frequencies_hz : (N,) float
        Fixed-base natural frequencies [Hz], ascending.
    shapes : (n_dof, N) float
        Mass-normalised mode shapes [kg^-1/2] at the DOFs that may carry a component.
    dof_node_ids : (n_dof,) int
        Node number of each row of `shapes`.
    dof_axes : (n_dof,) int
        Translation axis of each row of `shapes` (0 = x, 1 = y, 2 = z).
    participation : (N, 3) float
        Participation factors l [kg^1/2] for base translation along x, y, z.
    rigid_body_mass : (3,) float
        Mass moving with a unit base translation along x, y, z [kg] (zero for an axis the
        model lacks); supports included.
    name, source : str
        Label and origin (``builtin:paper_truss``, a file path).
    damping_ratio : (N,) float or None
        Modal damping ratios [-] when the source states them (e.g. a modal file), else None;
        analyses take their damping from the request.
    provenance : dict
        Where the model came from: source units, method, cutoff, completeness, hashes (for
        reports; never used in computations).

    """

    frequencies_hz: np.ndarray
    shapes: np.ndarray
    dof_node_ids: np.ndarray
    dof_axes: np.ndarray
    participation: np.ndarray
    rigid_body_mass: np.ndarray
    name: str = 'modal model'
    source: str = ''
    damping_ratio: np.ndarray | None = None
    provenance: dict = field(default_factory=dict, compare=False)

    @property
    def mode_count(self) -> int:
        """Number of fixed-base modes N."""
        return len(self.frequencies_hz)

    @cached_property
    def frequency_range_hz(self) -> tuple[float, float]:
        """Lowest and highest fixed-base natural frequency [Hz]."""
        return float(np.min(self.frequencies_hz)), float(np.max(self.frequencies_hz))

    @cached_property
    def total_mass(self) -> float:
        """Total mass of the structure [kg], the reference of mass ratios and percentages."""
        return float(np.max(self.rigid_body_mass))

    @property
    def axes(self) -> tuple[int, ...]:
        """Translation axes the model has (indices into ``DIRECTIONS``)."""
        return tuple(int(a) for a in np.flatnonzero(self.rigid_body_mass > 0))

    @property
    def effective_mass(self) -> np.ndarray:
        """Effective masses l**2 [kg], shape (N, 3)."""
        return self.participation**2

    @property
    def node_ids(self) -> np.ndarray:
        """Nodes that may carry a component, ascending."""
        return np.unique(self.dof_node_ids)

    def dof_index(self, node_id: int, axis: int) -> int:
        """Row of `shapes` for translation `axis` of `node_id`; raise `InputError` if absent."""
        rows = np.flatnonzero(self.dof_node_ids == node_id)
        if len(rows) == 0:
            raise InputError(f'node_id must be a free node of the model '
                             f'({_id_ranges(self.node_ids)}), got {show(node_id)}')
        match = rows[self.dof_axes[rows] == axis]
        if len(match) == 0:
            free = ''.join(DIRECTIONS[a] for a in self.dof_axes[rows])
            raise InputError(f'direction must be one of the free axes of node {node_id} '
                             f'({free}), got {show(DIRECTIONS[axis])}')
        return int(match[0])


def solve_modes(fe: FeModel, source: str = '') -> ModalModel:
    """
    Fixed-base modes of an FE model by a dense generalised eigen-solution.

    Parameters
    ----------
    fe : FeModel
        Stiffness [N/m] and mass [kg] with the grounded DOFs marked.
    source : str
        Origin recorded in the result.

    Returns
    -------
    ModalModel
        All modes of the internal DOFs, mass-normalised, each signed so that its largest
        component is positive.

    Notes
    -----
    With the DOFs split into internal i and grounded r (Eqs. 8-11), the modes solve
    (K_ii - Lambda M_ii) Phi = 0 with Phi^T M_ii Phi = I, and the participation factors
    for base translation are l = Phi^T (M_ii Phi_ir + M_ir Phi_rr), where Phi_ir and
    Phi_rr hold ones where a DOF's axis is the translation's axis.

    """
    free = ~fe.grounded
    if not free.any():
        raise ModelError('model must have at least one free DOF, got none')
    if not fe.grounded.any():
        raise ModelError('model must have at least one grounded DOF, got none')
    stiffness = fe.stiffness.toarray()
    mass = fe.mass.toarray()
    k_ii = stiffness[np.ix_(free, free)]
    m_ii = mass[np.ix_(free, free)]
    try:
        eigenvalues, shapes = scipy.linalg.eigh(k_ii, m_ii)
    except np.linalg.LinAlgError as exc:
        raise ModelError('mass matrix of the free DOFs must be positive definite, '
                         f'got {exc}') from exc
    if eigenvalues[0] <= 0:
        raise ModelError('stiffness of the free DOFs must be positive definite (the structure '
                         f'must be restrained), got eigenvalue {eigenvalues[0]:.3g}')
    signs = np.sign(shapes[np.argmax(np.abs(shapes), axis=0), np.arange(shapes.shape[1])])
    shapes = shapes * signs

    rigid = (fe.dof_axes[:, None] == np.arange(3)).astype(float)       # (n_dof, 3)
    participation = shapes.T @ (mass[free] @ rigid)      # Phi^T (M_ii Phi_ir + M_ir Phi_rr)
    rigid_body_mass = np.einsum('ia,ij,ja->a', rigid, mass, rigid)
    return ModalModel(
        frequencies_hz=np.sqrt(eigenvalues) / (2 * np.pi),
        shapes=shapes,
        dof_node_ids=fe.dof_node_ids[free],
        dof_axes=fe.dof_axes[free],
        participation=participation,
        rigid_body_mass=rigid_body_mass,
        name=fe.name,
        source=source,
    )


@dataclass(frozen=True)
class ModeSelection:
    """
    Modes kept for an analysis and what was left out.

    Attributes
    ----------
    indices : (n,) int
        0-based indices of the kept modes, ascending frequency.
    excluded_effective_mass : (3,) float
        Effective mass of the dropped modes along x, y, z [kg].

    """

    indices: np.ndarray
    excluded_effective_mass: np.ndarray

    @property
    def numbers(self) -> list[int]:
        """1-based mode numbers, as in the paper's tables."""
        return (np.asarray(self.indices) + 1).tolist()


def parse_mode_spec(text: str) -> str | list[int]:
    """Read 'all', 'auto' or a list of 1-based mode numbers ('1-5,7,8') from text."""
    spec = text.strip().lower()
    if spec in ('', 'all', 'auto'):
        return spec or 'all'
    numbers: list[int] = []
    try:
        for part in spec.split(','):
            first, _, last = part.partition('-')
            low, high = int(first), int(last or first)
            if high < low:
                within = '' if part.strip() == text.strip() else f' in {show(text)}'
                raise InputError(f'modes ranges must run from low to high, got reversed range '
                                 f'{show(part.strip())}{within}')
            span = range(low, high + 1)
            if len(numbers) + len(span) > MAX_MODE_NUMBERS:
                raise InputError(f'modes must list at most {MAX_MODE_NUMBERS} mode numbers, '
                                 f'got {show(text[:40] + "..." if len(text) > 40 else text)}')
            numbers.extend(span)
    except InputError:
        raise
    except ValueError:
        raise InputError("modes must be 'all', 'auto' or 1-based mode numbers like '1-5,7', "
                         f'got {show(text)}') from None
    return numbers


def select_modes(model: ModalModel, spec: str | Sequence[int], component_axis: int,
                 excitation: np.ndarray, band_limit_hz: float = np.inf) -> ModeSelection:
    """
    Choose the structure modes for an analysis.

    Parameters
    ----------
    model : ModalModel
        The structure.
    spec : 'all', 'auto' or sequence of int
        'all' keeps every mode; 'auto' applies the paper's rule: among the modes up to
        `band_limit_hz`, those whose effective mass exceeds 1 % of the total mass in an
        excitation direction or in the component's direction (this reproduces the paper's
        Table 2); a sequence gives 1-based numbers.
    component_axis : int
        Axis of the component's DOF.
    excitation : (n_inputs, 3) float
        Unit direction vectors of the uncorrelated base inputs.
    band_limit_hz : float
        Highest frequency of the input PSD [Hz]: 'auto' leaves out modes above it, which
        respond quasi-statically (the paper's Table 1 lists the nine modes below 500 Hz).

    """
    effective = model.effective_mass
    if isinstance(spec, str):
        spec = parse_mode_spec(spec)
    if spec == 'all':
        keep = np.ones(model.mode_count, dtype=bool)
    elif spec == 'auto':
        along_inputs = (model.participation @ np.asarray(excitation).T) ** 2
        relevant = np.column_stack([along_inputs, effective[:, component_axis]])
        keep = (np.any(relevant > AUTO_SELECTION_FRACTION * model.total_mass, axis=1)
                & (model.frequencies_hz <= band_limit_hz))
    else:
        listed = list(spec)                        # Python ints: 10**20 must not overflow
        if not listed or not all(1 <= n <= model.mode_count for n in listed):
            raise InputError(f'modes must be 1-based mode numbers from 1 to {model.mode_count}, '
                             f'got {show(list(spec))}')
        keep = np.zeros(model.mode_count, dtype=bool)
        keep[np.asarray(listed, dtype=int) - 1] = True
    if not keep.any():
        raise InputError(f'modes must select at least one mode, got {show(spec)}')
    return ModeSelection(indices=np.flatnonzero(keep),
                         excluded_effective_mass=effective[~keep].sum(axis=0))


def _id_ranges(ids: np.ndarray) -> str:
    """Compact text for a sorted id list: '2-13' or '2-5, 9'."""
    ids = np.asarray(ids)
    breaks = np.flatnonzero(np.diff(ids) != 1)
    starts = np.r_[ids[0], ids[breaks + 1]]
    ends = np.r_[ids[breaks], ids[-1]]
    parts = [f'{s}' if s == e else f'{s}-{e}' for s, e in zip(starts, ends)]
    return ', '.join(parts)
