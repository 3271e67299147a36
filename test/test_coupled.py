"""The coupled method against closed forms: a single-mode structure is a two-DOF chain."""

import numpy as np
import pytest

from randvib_ros.core.coupled import CoupledSystem, component_transfer
from randvib_ros.core.damping import Damping

# Base -- k1 -- m1 -- k2 -- m2 (component): the structure is one DOF, m1 on k1.
M1, K1 = 5.0, 4.0e6          # [kg], [N/m]
M2, K2 = 0.8, 9.0e5


def chain_as_modal():
    """One fixed-base mode of m1 on k1: f1, phi = 1/sqrt(m1), l = sqrt(m1)."""
    f1 = np.sqrt(K1 / M1) / (2 * np.pi)
    return np.array([f1]), np.array([1 / np.sqrt(M1)]), np.array([[np.sqrt(M1)]]), np.ones(1)


def test_coupled_frequencies_are_the_two_dof_roots():
    freq, phi, l_r, t = chain_as_modal()
    fc = np.sqrt(K2 / M2) / (2 * np.pi)
    modes = CoupledSystem.of(freq, phi, l_r, t).solve(M2, fc)
    # m1 m2 w^4 - (k1 m2 + k2 m1 + k2 m2) w^2 + k1 k2 = 0
    roots = np.roots([M1 * M2, -(K1 * M2 + K2 * M1 + K2 * M2), K1 * K2])
    expected = np.sort(np.sqrt(roots.real)) / (2 * np.pi)
    np.testing.assert_allclose(modes.frequencies_hz, expected, rtol=1e-12)
    # Mass-normalised in (q, delta): Psi^T M Psi = I, with Psi_q = (phi^T Psi_q) / phi.
    shapes = np.vstack([modes.mount_shapes / phi[0], modes.delta_shapes])
    mass = np.array([[1 + M2 * phi[0] ** 2, M2 * phi[0]], [M2 * phi[0], M2]])
    np.testing.assert_allclose(shapes.T @ mass @ shapes, np.eye(2), atol=1e-12)
    stiffness = np.diag([freq[0] ** 2, M2 * fc**2])
    np.testing.assert_allclose(shapes.T @ stiffness @ shapes, np.diag(modes.frequencies_hz**2),
                               rtol=1e-10, atol=1e-8)


def test_batched_solution_equals_one_by_one():
    freq, phi, l_r, t = chain_as_modal()
    masses, fcs = np.array([0.1, 0.8, 3.0]), np.array([50.0, 120.0, 400.0])
    batch = CoupledSystem.of(freq, phi, l_r, t).solve(masses[:, None], fcs[None, :])
    assert batch.frequencies_hz.shape == (3, 3, 2)
    for i, j in np.ndindex(3, 3):
        one = CoupledSystem.of(freq, phi, l_r, t).solve(masses[i], fcs[j])
        np.testing.assert_allclose(batch.frequencies_hz[i, j], one.frequencies_hz, rtol=1e-14)
        np.testing.assert_allclose(np.abs(batch.participation[i, j]), np.abs(one.participation),
                                   rtol=1e-12)


@pytest.mark.parametrize('as_printed', [False, True])                 # 'modal', 'paper'
def test_transfer_tends_to_the_undamped_two_dof_response(as_printed):
    freq, phi, l_r, t = chain_as_modal()
    fc = np.sqrt(K2 / M2) / (2 * np.pi)
    modes = CoupledSystem.of(freq, phi, l_r, t).solve(M2, fc)
    component, mount = component_transfer(modes, Damping.constant(1e-9), as_printed, fc)
    f = np.array([5.0, 60.0, 250.0, 900.0, 3000.0])            # away from the resonances
    w2 = (2 * np.pi * f) ** 2
    det = (K1 + K2 - w2 * M1) * (K2 - w2 * M2) - K2**2
    u2 = K1 * K2 / det                                         # absolute motion per base motion
    u1 = K1 * (K2 - w2 * M2) / det
    np.testing.assert_allclose(component(f)[0].real, u2, rtol=1e-7)
    np.testing.assert_allclose(mount(f)[0].real, u1, rtol=1e-7)


def test_modal_component_acceleration_vanishes_at_high_frequency():
    # Absolute acceleration of a spring-mounted mass falls off: the constant terms cancel.
    freq, phi, l_r, t = chain_as_modal()
    modes = CoupledSystem.of(freq, phi, l_r, t).solve(M2, 150.0)
    component, _ = component_transfer(modes, Damping.constant(0.05), False, 150.0)
    h, _, _ = component.pole_residue()
    assert abs(h[0]) < 1e-12
