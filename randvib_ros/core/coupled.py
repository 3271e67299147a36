"""
The coupled modal method (paper Sec. II, Eqs. 12-26): component on one DOF of a structure.

The structure is represented by N fixed-base modes; the component (mass m_c on a spring of
hard-mounted frequency f_c) adds one coordinate, its displacement delta relative to the
mounting DOF. In the coordinates (q, delta) the coupled equations of motion are (Eq. 12)

    [[I + m_c phi phi^T, m_c phi], [m_c phi^T, m_c]] (q, delta)''
        + diag(Lambda, m_c omega_c^2) (q, delta) = -F a(t),
    F = [l R + m_c phi t ; m_c t]                                  (Eq. 15, read [l], not [I])

where phi holds the mode shapes at the mounting DOF, l R the participation factors along
the excitation direction R, and t = R . e_c the rigid-body motion of the mounting DOF per unit
base motion. The N + 1 coupled modes Psi (mass-normalised) give the participation factors
L_j = -Psi_j^T F (Eq. 17) and each mode j the response L_j / (omega_j^2 - omega^2 + 2 i zeta_j
omega omega_j) (Eq. 14, read omega_j).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from randvib_ros.core.damping import Damping
from randvib_ros.core.errors import show
from randvib_ros.core.spectral import ModalTransfer

METHODS = ('modal', 'paper')
"""Named ways of turning the coupled response into accelerations.

'modal' (the default): absolute accelerations taken directly from the coupled modal
response, base motion + elastic motion of the mount + delta, every coupled mode damped by
its own ratio. This is exactly the uniform modal damping of the complete model, so with all
modes it equals the direct frequency response of the complete FE model.

'paper': Eq. 19 exactly as printed, the component's absolute acceleration obtained from
delta through the component's own spring and dashpot, -(omega_c^2 + 2 i zeta omega omega_c)
delta, and the mounting-point acceleration from Eq. 24 (hence Eq. 26). The dashpot
2 zeta omega_c m_c is not the damping that uniform modal damping puts between the component
and its mount, so this differs from 'modal' by 0.2-0.6 % on the paper's cases and more for
heavy, soft-mounted components.
"""


@dataclass(frozen=True)
class CoupledModes:
    """
    Modes of the structure with the component attached (fixed base).

    Attributes
    ----------
    frequencies_hz : (N+1,) float
        Coupled natural frequencies [Hz], ascending.
    shapes : (N+1, N+1) float
        Mass-normalised coupled mode shapes Psi in (q, delta) coordinates [kg^-1/2 * kg^1/2
        = -] for q rows and [kg^-1/2] for the delta row (the last).
    participation : (n_inputs, N+1) float
        L_j [kg^1/2] per uncorrelated base input.
    mount_shapes : (N,) float
        Structure mode shapes at the mounting DOF phi [kg^-1/2].
    rigid_motion : (n_inputs,) float
        Mounting-DOF rigid-body motion per unit base motion t [-].

    """

    frequencies_hz: np.ndarray
    shapes: np.ndarray
    participation: np.ndarray
    mount_shapes: np.ndarray
    rigid_motion: np.ndarray

    @property
    def mount_participation(self) -> np.ndarray:
        """phi^T Psi_q L: each coupled mode's share of the mount's motion (n_inputs, N+1)."""
        return (self.mount_shapes @ self.shapes[:-1]) * self.participation

    @property
    def delta_participation(self) -> np.ndarray:
        """Psi_{N+1,j} L_j: each coupled mode's share of delta (n_inputs, N+1)."""
        return self.shapes[-1] * self.participation


def solve_coupled(structure_freq_hz: np.ndarray, mount_shapes: np.ndarray,
                  participation: np.ndarray, rigid_motion: np.ndarray,
                  component_mass: float, component_freq_hz: float) -> CoupledModes:
    """
    Solve the coupled eigenproblem of Eq. 12 and the participation factors of Eq. 17.

    Parameters
    ----------
    structure_freq_hz : (N,) float
        Kept fixed-base frequencies of the structure [Hz].
    mount_shapes : (N,) float
        Their mass-normalised shapes at the mounting DOF [kg^-1/2].
    participation : (N, n_inputs) float
        Their participation factors along each input direction, l R [kg^1/2].
    rigid_motion : (n_inputs,) float
        Rigid-body motion of the mounting DOF per unit base motion, t [-].
    component_mass : float
        m_c [kg].
    component_freq_hz : float
        Hard-mounted natural frequency f_c [Hz].

    """
    phi = np.asarray(mount_shapes, float)
    n = len(phi)
    m_c = component_mass
    mass = np.empty((n + 1, n + 1))
    mass[:n, :n] = np.eye(n) + m_c * np.outer(phi, phi)
    mass[:n, n] = mass[n, :n] = m_c * phi
    mass[n, n] = m_c
    # K / (2 pi)^2 = diag(f_k^2, m_c f_c^2): eigenvalues come out in Hz^2, shapes unchanged.
    stiffness = np.diag(np.r_[np.asarray(structure_freq_hz, float) ** 2,
                              m_c * component_freq_hz**2])
    eigenvalues, shapes = scipy.linalg.eigh(stiffness, mass)
    forcing = np.vstack([participation + m_c * np.outer(phi, rigid_motion),
                         m_c * np.asarray(rigid_motion)[None, :]])       # F, (N+1, n_inputs)
    return CoupledModes(
        frequencies_hz=np.sqrt(eigenvalues),
        shapes=shapes,
        participation=-(shapes.T @ forcing).T,
        mount_shapes=phi,
        rigid_motion=np.asarray(rigid_motion, float),
    )


def component_transfer(modes: CoupledModes, damping: Damping, method: str,
                       component_freq_hz: float) -> tuple[ModalTransfer, ModalTransfer]:
    """
    Absolute accelerations of the component and of its mount per unit base acceleration.

    Returns
    -------
    (component, mount) : ModalTransfer, ModalTransfer
        Each batched over the uncorrelated inputs, shape (n_inputs,).

    Notes
    -----
    With D_j(f) = f_j^2 - f^2 + 2 i zeta_j f_j f:

    'modal':  component  t - sum_j (phi^T Psi_q,j + Psi_N+1,j) L_j f^2 / D_j
              mount      t - sum_j (phi^T Psi_q,j) L_j f^2 / D_j
    'paper':  component  -sum_j Psi_N+1,j L_j (f_c^2 + 2 i zeta f f_c) / D_j      (Eq. 20)
              mount      -sum_j Psi_N+1,j L_j (f_c^2 - f^2 + 2 i zeta f f_c) / D_j (Eq. 25)

    """
    freq = modes.frequencies_hz
    zeta = damping.at(freq)
    n_inputs = modes.participation.shape[0]
    batch_freq = np.broadcast_to(freq, (n_inputs, len(freq)))
    batch_zeta = np.broadcast_to(zeta, (n_inputs, len(freq)))
    zeros = np.zeros((n_inputs, len(freq)))
    t = modes.rigid_motion.astype(complex)

    def transfer(constant, a, b, c):
        return ModalTransfer(constant, np.stack([a, b, c], axis=-1).astype(complex),
                             batch_freq, batch_zeta)

    if method == 'modal':
        mount = modes.mount_participation
        elastic = mount + modes.delta_participation
        return (transfer(t, zeros, zeros, -elastic), transfer(t, zeros, zeros, -mount))
    if method == 'paper':
        zeta_c = float(damping.at(component_freq_hz))
        g = -modes.delta_participation
        a = g * component_freq_hz**2
        b = g * 2j * zeta_c * component_freq_hz
        none = np.zeros(n_inputs, complex)
        return (transfer(none, a, b, zeros), transfer(none, a, b, -g))
    raise ValueError(f'method must be one of {", ".join(METHODS)}, got {show(method)}')


def bare_transfer(structure_freq_hz: np.ndarray, mount_shapes: np.ndarray,
                  participation: np.ndarray, rigid_motion: np.ndarray,
                  damping: Damping) -> ModalTransfer:
    """
    Absolute acceleration of a structure DOF without the component, per unit base input.

    H(f) = t - sum_k phi_k (l R)_k f^2 / D_k(f), batched over the inputs (n_inputs,).
    """
    freq = np.asarray(structure_freq_hz, float)
    n_inputs = participation.shape[1]
    c = -(mount_shapes[:, None] * participation).T                      # (n_inputs, N)
    zeros = np.zeros_like(c)
    return ModalTransfer(np.asarray(rigid_motion, complex),
                         np.stack([zeros, zeros, c], axis=-1).astype(complex),
                         np.broadcast_to(freq, (n_inputs, len(freq))),
                         np.broadcast_to(damping.at(freq), (n_inputs, len(freq))))
