"""
Generated 3-D lattice trusses: spatial test structures of any size, for benchmarks and tests.

A lattice of nx x ny x nz nodes on a cubic grid, with a bar along every grid edge and one
diagonal across every cell face, so that each cell is a cube with triangulated faces
(statically rigid). The nodes of the face x = 0 are grounded in all three translations,
like a panel or bracket bolted along one edge.
"""

from __future__ import annotations

import math

import numpy as np

from randvib_ros.core.errors import ModelError
from randvib_ros.core.truss import Truss

ALUMINIUM = {'youngs_modulus': 7e10, 'density': 2700.0}
"""Material of the generated bars: Young's modulus [Pa] and density [kg/m^3]."""


def lattice_truss(nx: int, ny: int, nz: int, spacing: float = 0.1, area: float = 1e-4,
                  youngs_modulus: float = ALUMINIUM['youngs_modulus'],
                  density: float = ALUMINIUM['density']) -> Truss:
    """
    A cubic lattice truss of nx x ny x nz nodes, grounded on its face x = 0.

    Parameters
    ----------
    nx, ny, nz : int
        Nodes along x, y, z [-], each at least 2.
    spacing : float
        Grid pitch [m].
    area : float
        Bar cross-section [m^2].
    youngs_modulus : float
        [Pa].
    density : float
        [kg/m^3].

    Returns
    -------
    Truss
        3-D; node ids 1 + i + nx (j + ny k) for the node at (i, j, k) * spacing; 3 nx ny nz
        DOFs, 3 ny nz of them grounded.

    """
    for name, value in (('nx', nx), ('ny', ny), ('nz', nz)):
        if int(value) != value or value < 2:
            raise ModelError(f'{name} must be an integer of at least 2, got {value!r}')
    nx, ny, nz = int(nx), int(ny), int(nz)
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing='ij')
    index = np.arange(nx * ny * nz).reshape(nz, ny, nx).transpose(2, 1, 0)   # [i, j, k]
    coordinates = np.column_stack([i.ravel(order='F'), j.ravel(order='F'),
                                   k.ravel(order='F')]).astype(float) * spacing
    steps = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, 1), (0, 1, 1)]
    members = []
    for di, dj, dk in steps:
        a = index[:nx - di, :ny - dj, :nz - dk]
        b = index[di:, dj:, dk:]
        members.append(np.column_stack([a.ravel(), b.ravel()]))
    members = np.concatenate(members)
    n_members = len(members)
    fixed = np.zeros((nx * ny * nz, 3), dtype=bool)
    fixed[coordinates[:, 0] == 0.0] = True
    return Truss(
        node_ids=np.arange(1, nx * ny * nz + 1),
        coordinates=coordinates,
        members=members,
        area=np.full(n_members, float(area)),
        youngs_modulus=np.full(n_members, float(youngs_modulus)),
        density=np.full(n_members, float(density)),
        fixed=fixed,
        name=f'lattice {nx} x {ny} x {nz}',
    )


def panel_dimensions(dof_count: int, depth: int = 3, aspect: float = 2.0) -> tuple[int, int, int]:
    """
    Node counts (nx, ny, nz) of a panel-like lattice with about `dof_count` DOFs.

    A secondary-structure panel: `depth` node layers through the thickness, `aspect` times
    as long (x, away from the grounded edge) as it is wide (y).
    """
    if dof_count < 3 * 4 * depth:
        raise ModelError(f'dof_count must be at least {3 * 4 * depth}, got {dof_count!r}')
    ny = max(2, round(math.sqrt(dof_count / (3 * depth * aspect))))
    nx = max(2, round(dof_count / (3 * depth * ny)))
    return nx, ny, depth


def boom_dimensions(dof_count: int, section: int = 8) -> tuple[int, int, int]:
    """Node counts (nx, ny, nz) of a boom-like lattice: a `section` x `section` node truss."""
    if dof_count < 3 * 2 * section**2:
        raise ModelError(f'dof_count must be at least {3 * 2 * section**2}, got {dof_count!r}')
    return max(2, round(dof_count / (3 * section**2))), section, section
