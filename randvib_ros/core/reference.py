"""
Direct frequency response of the complete FE model: the NASTRAN-equivalent reference.

The structure's full stiffness and mass matrices are extended by the component (a grid
with mass m_c joined to the mounting DOF by a spring k_c = m_c (2 pi f_c)^2, absolute
coordinates, as a CELAS/CONM2 pair would be), the base moves rigidly, and the complex
dynamic stiffness is solved at every frequency. Damping is modal damping of the complete
fixed-base model, C = M Psi diag(2 zeta_j omega_j) Psi^T M, the model NASTRAN's column in the
paper matches. This checks the coupled method by another path; it is not the product's path
(it costs a linear solve of the whole model per frequency).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from randvib_ros.core.damping import Damping
from randvib_ros.core.psd import PsdSpec
from randvib_ros.core.spectral import RESONANCE_MARKS, integrate_adaptive
from randvib_ros.core.truss import FeModel


@dataclass(frozen=True)
class DirectResponse:
    """
    Direct FRF of structure + component for one component placement.

    Attributes
    ----------
    stiffness, mass, damping : (n, n) float
        Stiffness [N/m], mass [kg] and damping [N s/m] matrices of the free DOFs of the
        structure, then the component's DOF (last).
    load : (n,) float
        Inertia load per unit base acceleration, M_eff [kg].
    rigid : (n,) float
        Each DOF's motion for a unit base motion along the excitation [-].
    mount, component : int
        Rows of the mounting DOF and of the component.
    frequencies_hz : (n,) float
        Natural frequencies of the complete fixed-base model [Hz].
    damping_ratios : (n,) float
        Damping ratio at each of those frequencies [-], where resonance peaks are resolved.

    """

    stiffness: np.ndarray
    mass: np.ndarray
    damping: np.ndarray
    load: np.ndarray
    rigid: np.ndarray
    mount: int
    component: int
    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray

    def accelerations(self, freq_hz) -> tuple[np.ndarray, np.ndarray]:
        """Absolute accelerations (component, mount) per unit base acceleration, (n_f,) complex."""
        f = np.atleast_1d(np.asarray(freq_hz, float))
        omega = 2 * np.pi * f
        dynamic = (self.stiffness[None] - omega[:, None, None] ** 2 * self.mass[None]
                   + 1j * omega[:, None, None] * self.damping[None])
        # Relative displacement x solves Z x = -M_eff a; absolute acceleration = rigid - w^2 x.
        rhs = np.broadcast_to(-self.load, (len(f), len(self.load)))[..., None]
        x = np.linalg.solve(dynamic, rhs)
        accel = self.rigid[None, :] - omega[:, None] ** 2 * x[..., 0]
        return accel[:, self.component], accel[:, self.mount]

    def mean_squares(self, psd: PsdSpec, rtol: float = 1e-9) -> tuple[float, float]:
        """Mean squares (component, mount) over the PSD band [(m/s^2)^2], adaptive quadrature."""
        f_lo, f_hi = psd.band_hz
        widths = self.damping_ratios[:, None] * RESONANCE_MARKS
        marks = (self.frequencies_hz[:, None] * (1 + widths)).ravel()
        edges = np.unique(np.r_[psd.freq_hz, marks[(marks > f_lo) & (marks < f_hi)]])
        results = []
        for which in (0, 1):
            def integrand(f, which=which):
                return np.abs(self.accelerations(f)[which]) ** 2 * psd(f)
            results.append(integrate_adaptive(integrand, edges, rtol=rtol))
        return results[0], results[1]


def direct_response(fe: FeModel, mount_dof: int, component_mass: float,
                    fc_hz: float, excitation: np.ndarray,
                    damping: Damping, damping_model: str = 'coupled') -> DirectResponse:
    """
    Assemble the complete model for a component on FE DOF `mount_dof`.

    Parameters
    ----------
    fe : FeModel
        The structure's matrices (all DOFs, grounded ones marked).
    mount_dof : int
        Index of the mounting DOF in `fe` (must be free).
    component_mass : float
        m_c [kg].
    fc_hz : float
        Hard-mounted frequency f_c [Hz].
    excitation : (3,) float
        Unit direction of the base acceleration.
    damping : Damping
        Damping ratios [-].
    damping_model : str
        'coupled': modal damping of the complete model, every mode of structure + component
        at its ratio (what the 'modal' and 'paper' methods assume). 'separate': modal damping
        of the bare structure's fixed-base modes plus a dashpot 2 zeta m_c omega_c [N s/m]
        across the component's spring (what the 'receptance' method assumes).

    """
    free = np.flatnonzero(~fe.grounded)
    n = len(free)
    stiffness_full = fe.stiffness.toarray()
    mass_full = fe.mass.toarray()
    k_c = component_mass * (2 * np.pi * fc_hz) ** 2
    mount = int(np.flatnonzero(free == mount_dof)[0])
    comp = n

    stiffness = np.zeros((n + 1, n + 1))
    stiffness[:n, :n] = stiffness_full[np.ix_(free, free)]
    stiffness[[mount, comp], [mount, comp]] += k_c
    stiffness[mount, comp] -= k_c
    stiffness[comp, mount] -= k_c
    mass = np.zeros((n + 1, n + 1))
    mass[:n, :n] = mass_full[np.ix_(free, free)]
    mass[comp, comp] = component_mass

    # Rigid-body motion per unit base translation: every DOF moves by its axis' share.
    axis_of = np.r_[fe.dof_axes[free], fe.dof_axes[mount_dof]]
    rigid = np.asarray(excitation, float)[axis_of]
    rigid_grounded = np.asarray(excitation, float)[fe.dof_axes[fe.grounded]]
    load = mass @ rigid
    load[:n] += mass_full[np.ix_(free, np.flatnonzero(fe.grounded))] @ rigid_grounded

    eigenvalues, shapes = scipy.linalg.eigh(stiffness, mass)
    omega = np.sqrt(eigenvalues)
    if damping_model == 'coupled':
        dashpots = mass @ _modal_damping(shapes, omega, damping) @ mass
    elif damping_model == 'separate':
        m_ii = mass[:n, :n]
        bare_values, bare_shapes = scipy.linalg.eigh(stiffness_full[np.ix_(free, free)], m_ii)
        dashpots = np.zeros((n + 1, n + 1))
        dashpots[:n, :n] = m_ii @ _modal_damping(bare_shapes, np.sqrt(bare_values),
                                                 damping) @ m_ii
        c = 2 * float(damping.at(fc_hz)) * component_mass * (
            2 * np.pi * fc_hz)
        dashpots[[mount, comp], [mount, comp]] += c
        dashpots[mount, comp] -= c
        dashpots[comp, mount] -= c
    else:
        raise ValueError(f"damping_model must be 'coupled' or 'separate', got {damping_model!r}")
    return DirectResponse(stiffness=stiffness, mass=mass, damping=dashpots,
                          load=load, rigid=rigid, mount=mount, component=comp,
                          frequencies_hz=omega / (2 * np.pi),
                          damping_ratios=np.asarray(damping.at(omega / (2 * np.pi)), float))


def _modal_damping(shapes: np.ndarray, omega: np.ndarray, damping: Damping) -> np.ndarray:
    """Psi diag(2 zeta_j omega_j) Psi^T; M (this) M is the damping matrix [N s/m]."""
    return shapes @ np.diag(2 * damping.at(omega / (2 * np.pi)) * omega) @ shapes.T
