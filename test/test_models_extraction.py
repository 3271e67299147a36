"""Modal extraction: dense = a direct eigen-solution, sparse = dense, cutoffs, completeness,
6-DOF nodes."""

import warnings

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from randvib_ros.core.errors import ModelError
from randvib_ros.core.extraction import (
    CompletenessWarning,
    check_fe_model,
    completeness_of,
    extract_modes,
)
from randvib_ros.core.lattice import boom_dimensions, lattice_truss, panel_dimensions
from randvib_ros.core.truss import FeModel, assemble_truss, paper_truss


@pytest.fixture(scope='module')
def truss_fe():
    return assemble_truss(paper_truss())


@pytest.fixture(scope='module')
def lattice_fe():
    return assemble_truss(lattice_truss(6, 3, 3, spacing=0.2))      # 162 DOF, 135 free


def _quiet(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', CompletenessWarning)
        return extract_modes(*args, **kwargs)


def test_dense_extraction_matches_a_direct_eigen_solution(truss_fe):
    """The modes, signs, participation and rigid-body mass, computed here from the matrices."""
    free = ~truss_fe.grounded
    stiffness, mass = truss_fe.stiffness.toarray(), truss_fe.mass.toarray()
    eigenvalues, shapes = scipy.linalg.eigh(stiffness[np.ix_(free, free)],
                                            mass[np.ix_(free, free)])
    shapes *= np.sign(shapes[np.argmax(np.abs(shapes), axis=0), np.arange(len(eigenvalues))])
    rigid = (truss_fe.dof_axes[:, None] == np.arange(3)).astype(float)
    result = extract_modes(truss_fe)
    assert result.method == 'dense eigh' and result.complete_to_cutoff
    model = result.model
    np.testing.assert_allclose(model.frequencies_hz, np.sqrt(eigenvalues) / (2 * np.pi),
                               rtol=1e-12)
    np.testing.assert_allclose(model.shapes, shapes, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(model.participation, shapes.T @ (mass[free] @ rigid),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(model.rigid_body_mass, np.diag(rigid.T @ mass @ rigid),
                               rtol=1e-12)
    np.testing.assert_array_equal(model.dof_node_ids, truss_fe.dof_node_ids[free])


def test_all_modes_capture_exactly_the_reachable_mass(truss_fe):
    result = extract_modes(truss_fe)
    free_mass = truss_fe.mass.diagonal()[~truss_fe.grounded]
    axes = truss_fe.dof_axes[~truss_fe.grounded]
    for axis in (0, 1):
        assert result.completeness.reachable_mass[axis] == pytest.approx(
            free_mass[axes == axis].sum(), rel=1e-12)
        assert result.completeness.captured[axis] == pytest.approx(
            result.completeness.reachable_mass[axis], rel=1e-10)
    assert result.completeness.fraction_of_total[0] == pytest.approx(66.9 / 71.5, abs=1e-3)
    assert result.completeness.low_axes == ()


def test_cutoff_and_mode_count_whichever_first(truss_fe):
    by_cutoff = _quiet(truss_fe, max_frequency_hz=300.0)
    assert by_cutoff.model.mode_count == 5 and by_cutoff.complete_to_cutoff
    by_count = _quiet(truss_fe, max_frequency_hz=300.0, max_modes=3)
    assert by_count.model.mode_count == 3 and not by_count.complete_to_cutoff
    assert by_count.model.frequencies_hz[-1] == pytest.approx(144.4, rel=1e-3)


def test_low_completeness_warns(truss_fe):
    with pytest.warns(CompletenessWarning, match=r'2 modes up to 100 Hz .* x 2\.8 % of the total '
                      r'mass where they could carry 93\.6 % \(less than 90 % of it\)'):
        result = extract_modes(truss_fe, max_frequency_hz=100.0)
    assert result.completeness.low_axes == (0,)           # y: 90.5 % of the reachable mass


def test_cutoff_below_the_first_mode_is_an_error(truss_fe):
    with pytest.raises(ModelError, match=r'mode at or below .* 10 Hz, got a lowest mode of '
                                         r'22\.49 Hz'):
        extract_modes(truss_fe, max_frequency_hz=10.0)


def test_sparse_shift_invert_matches_dense(lattice_fe):
    dense = extract_modes(lattice_fe, max_modes=40)
    sparse = _quiet(lattice_fe, max_modes=40, dense_limit=0)
    assert sparse.method == 'shift-invert eigsh'
    np.testing.assert_allclose(sparse.model.frequencies_hz, dense.model.frequencies_hz,
                               rtol=1e-9)
    # modes are unique up to sign (no repeated frequencies here): compare signed products
    np.testing.assert_allclose(sparse.model.effective_mass, dense.model.effective_mass,
                               rtol=1e-7, atol=1e-9 * dense.model.total_mass)
    np.testing.assert_allclose(np.abs(sparse.model.shapes), np.abs(dense.model.shapes),
                               rtol=1e-6, atol=1e-9)


def test_sparse_cutoff_grows_the_block_until_the_cutoff(lattice_fe):
    dense = extract_modes(lattice_fe, max_frequency_hz=2000.0)
    assert dense.model.mode_count > 24                  # more than the first eigsh block
    sparse = _quiet(lattice_fe, max_frequency_hz=2000.0, dense_limit=0)
    assert sparse.complete_to_cutoff
    np.testing.assert_allclose(sparse.model.frequencies_hz, dense.model.frequencies_hz,
                               rtol=1e-9)


def test_spatial_lattice_geometry():
    truss = lattice_truss(4, 3, 2, spacing=0.5, area=2e-4)
    fe = assemble_truss(truss)
    assert len(fe.dof_node_ids) == 3 * 24 and fe.grounded.sum() == 3 * 6
    edges = 3 * 3 * 2 + 4 * 2 * 2 + 4 * 3 * 1
    diagonals = 3 * 2 * 2 + 3 * 3 * 1 + 4 * 2 * 1
    assert len(truss.members) == edges + diagonals
    length = 0.5 * (edges + np.sqrt(2) * diagonals)
    result = extract_modes(fe)
    assert result.model.rigid_body_mass == pytest.approx(np.full(3, 2700 * 2e-4 * length))
    assert result.model.axes == (0, 1, 2)
    assert np.all(result.model.frequencies_hz > 0)
    assert panel_dimensions(100_000) == (148, 75, 3)
    assert boom_dimensions(100_000) == (521, 8, 8)


def _with_rotations(fe: FeModel, rotary_inertia: float) -> FeModel:
    """Add three decoupled rotations per node (springs, optional inertia) to a 3-D model."""
    nodes = np.unique(fe.dof_node_ids)
    spring = 1e3 * np.ones(3 * len(nodes))
    k = sp.block_diag([fe.stiffness, sp.diags(spring)]).tocsr()
    m = sp.block_diag([fe.mass, sp.diags(rotary_inertia * np.ones(3 * len(nodes)))]).tocsr()
    return FeModel(k, m, np.r_[fe.dof_node_ids, np.repeat(nodes, 3)],
                   np.r_[fe.dof_axes, np.tile([3, 4, 5], len(nodes))],
                   np.r_[fe.grounded, np.zeros(3 * len(nodes), bool)], 'six dof')


@pytest.mark.parametrize('inertia', [0.0, 1e-12])
def test_six_dof_nodes_keep_translation_rows_only(lattice_fe, inertia):
    plain = _quiet(lattice_fe, max_frequency_hz=1500.0)
    six = _quiet(_with_rotations(lattice_fe, inertia), max_frequency_hz=1500.0)
    assert set(six.model.dof_axes.tolist()) == {0, 1, 2}
    assert len(six.model.dof_node_ids) == len(plain.model.dof_node_ids)
    # massless or very light decoupled rotations leave the translational modes unchanged
    np.testing.assert_allclose(six.model.frequencies_hz, plain.model.frequencies_hz,
                               rtol=1e-9)
    np.testing.assert_allclose(six.model.effective_mass, plain.model.effective_mass,
                               rtol=1e-6, atol=1e-9)


def test_completeness_of_a_loaded_model(truss_fe):
    model = extract_modes(truss_fe).model
    report = completeness_of(model)
    assert report.fraction[0] == pytest.approx(66.9 / 71.5, abs=1e-3)
    assert 'x 93.6 %' in report.summary()


def _fe(k, m, grounded=(True, False, False)):
    return FeModel(sp.csr_matrix(np.array(k, float)), sp.csr_matrix(np.array(m, float)),
                   np.array([1, 2, 3]), np.zeros(3, int), np.array(grounded), 'tiny')


K3 = [[2, -1, 0], [-1, 2, -1], [0, -1, 1]]


@pytest.mark.parametrize('k, m, grounded, match', [
    ([[2, -1, 0], [-1.1, 2, -1], [0, -1, 1]], np.eye(3), (True, False, False),
     r'stiffness matrix must be symmetric, got max asymmetry 0\.05'),
    (K3, np.diag([1, np.nan, 1]), (True, False, False),
     'mass matrix entries must be finite, got 1 NaN or inf'),
    (K3, np.diag([1, -1, 1]), (True, False, False),
     r'mass matrix must be positive semi-definite, got diagonal entry -1 at node 2 x'),
    (K3, np.eye(3), (False, False, False), 'at least one grounded DOF'),
    (K3, np.eye(3), (True, True, True), 'at least one free DOF'),
])
def test_matrix_checks(k, m, grounded, match):
    with pytest.raises(ModelError, match=match):
        check_fe_model(_fe(k, m, grounded))


@pytest.mark.parametrize('dense_limit', [1500, 0])
def test_indefinite_stiffness_is_refused(dense_limit):
    k = [[2, -1, 0, 0], [-1, -3, -1, 0], [0, -1, 2, -1], [0, 0, -1, 1]]
    fe = FeModel(sp.csr_matrix(np.array(k, float)), sp.identity(4, format='csr'),
                 np.arange(1, 5), np.zeros(4, int), np.array([1, 0, 0, 0], bool), 'bad')
    with pytest.raises(ModelError, match='stiffness of the free DOFs must be positive definite'):
        _quiet(fe, dense_limit=dense_limit, max_modes=1)


@pytest.mark.parametrize('dense_limit', [1500, 0])
def test_unrestrained_structure_is_refused(dense_limit):
    k = [[1, -1, 0, 0], [-1, 2, -1, 0], [0, -1, 1, 0], [0, 0, 0, 1]]   # DOFs 2-3 float free
    fe = FeModel(sp.csr_matrix(np.array(k, float)), sp.identity(4, format='csr'),
                 np.arange(1, 5), np.zeros(4, int), np.array([0, 0, 0, 1], bool), 'loose')
    with pytest.raises(ModelError, match='must be restrained'):
        _quiet(fe, dense_limit=dense_limit, max_modes=1)


def test_nested_dissection_order_and_results(lattice_fe, monkeypatch):
    from randvib_ros.core import extraction

    free = ~lattice_fe.grounded
    k_ii = lattice_fe.stiffness[free][:, free]
    nodes = lattice_fe.dof_node_ids[free]
    perm = extraction.dof_nested_dissection(k_ii, nodes, leaf=4)
    assert sorted(perm.tolist()) == list(range(len(nodes)))
    ordered = nodes[perm]
    # each node's DOFs stay together
    changes = np.count_nonzero(np.diff(ordered) != 0)
    assert changes == len(np.unique(nodes)) - 1
    monkeypatch.setattr(extraction, 'NESTED_DISSECTION_MIN', 0)
    dense = _quiet(lattice_fe, max_modes=30)
    sparse = _quiet(lattice_fe, max_modes=30, dense_limit=0)
    np.testing.assert_allclose(sparse.model.frequencies_hz, dense.model.frequencies_hz,
                               rtol=1e-9)
    np.testing.assert_allclose(sparse.model.effective_mass, dense.model.effective_mass,
                               rtol=1e-7, atol=1e-9 * dense.model.total_mass)
