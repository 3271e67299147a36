"""Bar (truss) finite elements: assembly of stiffness and mass, and the paper's truss."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from randvib_ros.core.errors import ModelError, show


@dataclass(frozen=True)
class Truss:
    """
    Pin-jointed bar structure in 2-D (planar) or 3-D (spatial).

    Attributes
    ----------
    node_ids : (n_nodes,) int
        User node numbers.
    coordinates : (n_nodes, n_dim) float
        Node positions [m]; n_dim is 2 (x, y) or 3 (x, y, z).
    members : (n_members, 2) int
        Row indices into `node_ids` of each bar's end nodes.
    area : (n_members,) float
        Cross-section areas [m^2].
    youngs_modulus : (n_members,) float
        Young's moduli [Pa].
    density : (n_members,) float
        Mass densities [kg/m^3].
    fixed : (n_nodes, n_dim) bool
        True where a translation is grounded (the interface to the primary structure).
    name : str
        Label for reports.

    """

    node_ids: np.ndarray
    coordinates: np.ndarray
    members: np.ndarray
    area: np.ndarray
    youngs_modulus: np.ndarray
    density: np.ndarray
    fixed: np.ndarray
    name: str = 'truss'

    @property
    def n_dim(self) -> int:
        """Number of translations per node (2 or 3)."""
        return self.coordinates.shape[1]

    def member_lengths(self) -> np.ndarray:
        """Bar lengths [m]."""
        delta = self.coordinates[self.members[:, 1]] - self.coordinates[self.members[:, 0]]
        return np.linalg.norm(delta, axis=1)


@dataclass(frozen=True)
class FeModel:
    """
    Assembled finite-element matrices with their DOF map.

    Attributes
    ----------
    stiffness : (n_dof, n_dof) sparse
        Stiffness matrix [N/m].
    mass : (n_dof, n_dof) sparse
        Mass matrix [kg].
    dof_node_ids : (n_dof,) int
        Node number of each DOF.
    dof_axes : (n_dof,) int
        Translation axis of each DOF (0 = x, 1 = y, 2 = z).
    grounded : (n_dof,) bool
        True for the DOFs fixed to the primary structure (the set r of the paper).
    name : str
        Label for reports.

    """

    stiffness: sp.csr_matrix
    mass: sp.csr_matrix
    dof_node_ids: np.ndarray
    dof_axes: np.ndarray
    grounded: np.ndarray
    name: str = 'fe model'


def assemble_truss(truss: Truss, lumped_mass: bool = True) -> FeModel:
    """
    Assemble the stiffness and mass matrices of a truss.

    Parameters
    ----------
    truss : Truss
        The structure.
    lumped_mass : bool
        True (the NASTRAN default for rods): rho*A*L/2 [kg] on each end node in every
        translation. False: the consistent bar mass rho*A*L/6 * [[2, 1], [1, 2]] per axis.

    Returns
    -------
    FeModel
        DOFs ordered node by node, axis by axis.

    Notes
    -----
    A bar of axial stiffness E*A/L [N/m] with unit direction c contributes
    E*A/L * [[c c^T, -c c^T], [-c c^T, c c^T]].

    """
    n_nodes, n_dim = truss.coordinates.shape
    lengths = truss.member_lengths()
    if np.any(lengths <= 0):
        bad = int(np.flatnonzero(lengths <= 0)[0])
        raise ModelError(f'member {bad} length must be positive, got {show(lengths[bad])}')
    cosines = (truss.coordinates[truss.members[:, 1]]
               - truss.coordinates[truss.members[:, 0]]) / lengths[:, None]
    axial = truss.youngs_modulus * truss.area / lengths
    block = axial[:, None, None] * cosines[:, :, None] * cosines[:, None, :]
    element_k = np.block([[block, -block], [-block, block]])

    bar_mass = truss.density * truss.area * lengths
    eye = np.eye(n_dim)
    pattern = (np.block([[eye, 0 * eye], [0 * eye, eye]]) / 2 if lumped_mass
               else np.block([[2 * eye, eye], [eye, 2 * eye]]) / 6)
    element_m = bar_mass[:, None, None] * pattern

    dofs = (truss.members[:, :, None] * n_dim + np.arange(n_dim)).reshape(len(lengths), -1)
    rows = np.repeat(dofs, 2 * n_dim, axis=1).ravel()
    cols = np.tile(dofs, (1, 2 * n_dim)).ravel()
    n_dof = n_nodes * n_dim
    stiffness = sp.coo_matrix((element_k.ravel(), (rows, cols)), shape=(n_dof, n_dof)).tocsr()
    mass = sp.coo_matrix((element_m.ravel(), (rows, cols)), shape=(n_dof, n_dof)).tocsr()
    return FeModel(
        stiffness=stiffness,
        mass=mass,
        dof_node_ids=np.repeat(truss.node_ids, n_dim),
        dof_axes=np.tile(np.arange(n_dim), n_nodes),
        grounded=truss.fixed.ravel().copy(),
        name=truss.name,
    )


def cantilever_truss(bays: int = 6, name: str = '') -> Truss:
    """
    A planar cantilever truss of `bays` 1 m x 1 m bays, pinned at its root (x = 0).

    Bottom and top chords, a vertical at x = 1..bays [m] (none between the support nodes)
    and one diagonal per bay from the bottom node at x = i to the top node at x = i + 1;
    aluminium bars of E = 7e10 Pa, density 2700 kg/m^3, area 1e-3 m^2; 4 * bays free DOFs.
    Nodes 1..bays+1 run along the bottom chord from the root, nodes bays+2..2 bays+2 along
    the top chord from the tip back to the root. ``bays=6`` is the paper's truss.
    """
    if bays < 1:
        raise ModelError(f'bays must be at least 1, got {show(bays)}')
    bottom = {i: i + 1 for i in range(bays + 1)}          # x = i [m] -> node id
    top = {i: 2 * bays + 2 - i for i in range(bays + 1)}
    node_ids = np.arange(1, 2 * bays + 3)
    coordinates = np.zeros((len(node_ids), 2))
    for i in range(bays + 1):
        coordinates[bottom[i] - 1] = (i, 0.0)
        coordinates[top[i] - 1] = (i, 1.0)
    pairs = ([(bottom[i], bottom[i + 1]) for i in range(bays)]
             + [(top[i], top[i + 1]) for i in range(bays)]
             + [(bottom[i], top[i]) for i in range(1, bays + 1)]
             + [(bottom[i], top[i + 1]) for i in range(bays)])
    members = np.array(pairs) - 1
    n_members = len(members)
    fixed = np.zeros((len(node_ids), 2), dtype=bool)
    fixed[[bottom[0] - 1, top[0] - 1]] = True
    return Truss(
        node_ids=node_ids,
        coordinates=coordinates,
        members=members,
        area=np.full(n_members, 1e-3),
        youngs_modulus=np.full(n_members, 7e10),
        density=np.full(n_members, 2700.0),
        fixed=fixed,
        name=name or f'cantilever truss, {bays} bays',
    )


def paper_truss() -> Truss:
    """
    Return the truss of the paper's Sec. III (reconstructed, see docs/reference-truss.md).

    A planar 6 m x 1 m aluminium truss: E = 7e10 Pa, density 2700 kg/m^3, area 1e-3 m^2,
    24 bars (12 chords, 6 verticals at x = 1..6 m, 6 diagonals rising toward the tip),
    71.51 kg in all. Nodes 1..7 run along the bottom chord from the root, (0, 0) to (6, 0);
    nodes 8..14 along the top chord from the tip back to the root, (6, 1) to (0, 1).
    Nodes 1 and 14 are pinned.
    """
    return cantilever_truss(6, name='paper truss (Sec. III)')
