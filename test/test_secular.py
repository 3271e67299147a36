"""The secular-equation solver of diagonal-plus-rank-one matrices against a dense solver."""

from hypothesis import given, seed, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from randvib_ros.core.coupled import CoupledSystem, _dense_solution
from randvib_ros.core.placement import PlacementSpec, resolve_placement
from randvib_ros.core.secular import solve_one


def dense(d, z, rho):
    return np.linalg.eigh(np.diag(d) + rho * np.outer(z, z))


def solve(d, z, rho, projections):
    """`solve_one` on one matrix: (eigenvalues, projections, solved)."""
    n = len(d)
    values, projected = np.empty(n), np.empty((len(projections), n))
    solved = solve_one(d, z.copy(), rho, projections, values, projected, np.empty((n, n)))
    return values, projected, solved


def full_vectors(d, z, rho):
    """Every eigenvector (identity projections) of one matrix: (values, V) with V[:, k]."""
    values, projected, solved = solve(d, z, rho, np.eye(len(d)))
    assert solved
    return values, projected


def needs_deflation(d, z, rho):
    """LAPACK's test (dlaed2): a negligible z entry or two (nearly) equal poles."""
    tol = 8 * np.finfo(float).eps * max(d[-1], rho * z @ z)
    return bool((rho * z**2 <= tol).any() or (np.diff(d) <= tol).any())


@seed(20261215)
@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 30), log_rho=st.floats(-6, 6), log_z=st.floats(-4, 2),
       data=st.data())
def test_eigen_pairs_equal_a_dense_solution_and_are_orthonormal(n, log_rho, log_z, data):
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    d = np.concatenate([[0.0], np.sort(rng.uniform(1.0, 1e6, n - 1))])
    z = rng.normal(size=n) * 10**log_z
    rho = 10**log_rho
    if needs_deflation(d, z, rho):
        assert not solve(d, z, rho, np.eye(n))[2]
        return
    values, vectors = full_vectors(d, z, rho)
    expected_values, _ = dense(d, z, rho)
    scale = max(d[-1], rho * z @ z)
    np.testing.assert_allclose(values, expected_values, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(vectors.T @ vectors, np.eye(n), atol=1e-12)
    matrix = np.diag(d) + rho * np.outer(z, z)
    np.testing.assert_allclose(vectors @ np.diag(values) @ vectors.T, matrix, rtol=0,
                               atol=1e-12 * scale)


def test_roots_next_to_their_poles_keep_their_relative_accuracy():
    # A very light component: roots within 1e-10 relative of their poles. The eigenvectors
    # depend on lambda - d_i, so that distance must be accurate, not only lambda; then even
    # their tiny components are right to many digits (a dense solver gets them only to
    # 1e-16 absolute). First-order perturbation theory for the root next to d_i gives
    # v_j = rho z_j z_i / ((d_i - d_j) (1 - rho / d_i)) for j != i, v_i = 1.
    d = np.array([0.0, 1.0, 4.0, 9.0])
    z = np.array([-1.0, 1e-5, 2e-5, 3e-5])
    rho = 0.5                                       # the component's root lies below d_1
    _, vectors = full_vectors(d, z, rho)
    np.testing.assert_allclose(vectors.T @ vectors, np.eye(4), atol=1e-13)
    for i in (1, 2, 3):
        v = vectors[:, i] / vectors[i, i]
        others = np.arange(4) != i
        expected = rho * z[others] * z[i] / ((d[i] - d[others]) * (1 - rho / d[i]))
        np.testing.assert_allclose(v[others], expected, rtol=1e-8)


@pytest.mark.parametrize('case', ['zero entry', 'repeated pole'])
def test_matrices_that_need_deflation_are_handed_back(case):
    d = np.array([0.0, 1.0, 4.0, 9.0])
    z = np.array([-1.0, 0.3, 0.2, 0.1])
    if case == 'zero entry':
        z[2] = 0.0
    else:
        d[2] = d[1]
    _, _, solved = solve(d, z, 2.0, np.eye(4))
    assert not solved


def test_a_mode_without_motion_at_the_mount_is_solved_densely():
    # Mode 2 does not move the mount: it needs deflation, and the dense solver answers.
    freq, phi = np.array([10.0, 20.0, 35.0]), np.array([0.4, 0.0, -0.3])
    l_r, t = np.array([[2.0], [1.0], [0.5]]), np.ones(1)
    modes = CoupledSystem.of(freq, phi, l_r, t).solve(np.array([0.5, 2.0]), np.array([15.0, 20.0]))
    values, projected = _dense_solution(freq**2, phi, l_r, np.array([0.5, 2.0]),
                                        np.array([15.0, 20.0]))
    np.testing.assert_allclose(modes.frequencies_hz**2, values, rtol=1e-13)
    np.testing.assert_allclose(np.abs(modes.mount_shapes), np.abs(projected[:, 1]), atol=1e-13)
    assert np.isclose(modes.frequencies_hz, 20.0, rtol=1e-14).any(axis=1).all()


def test_coupled_solution_equals_the_dense_one_on_the_paper_truss(truss, paper_psd):
    # Products of two projections do not depend on an eigenvector's sign.
    where = resolve_placement(truss, paper_psd, PlacementSpec(node_id=8, direction='x'))
    freq, phi, l_r, t = where.structure
    rng = np.random.default_rng(3)
    mu = np.concatenate([10 ** rng.uniform(-6, 0, 300), np.full(len(freq), 1e-6)])
    fc = np.concatenate([10 ** rng.uniform(0.5, 3.2, 300), freq])       # ... and tuned
    mass = mu * truss.total_mass
    modes = CoupledSystem.of(freq, phi, l_r, t).solve(mass, fc)
    values, projected = _dense_solution(freq**2, phi, l_r, mass, fc)
    # A dense solver's eigenvalues are accurate to rounding of the largest one, not each.
    np.testing.assert_allclose(modes.frequencies_hz**2, values, rtol=0,
                               atol=1e-13 * values.max())
    root_m = np.sqrt(mass)[:, None]
    v_s, mount, forcing = projected[:, 0], projected[:, 1], projected[:, 2]
    participation = -(forcing + t[0] * root_m * v_s)
    for got, expected in ((modes.mount_participation[:, 0], mount * participation),
                          (modes.delta_participation[:, 0],
                           (v_s / root_m - mount) * participation)):
        error = np.abs(got - expected).max(axis=1) / np.abs(expected).max(axis=1)
        assert error.max() < 1e-10, (error.max(), mu[error.argmax()], fc[error.argmax()])
