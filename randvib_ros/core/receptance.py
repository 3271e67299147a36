"""
The rank-one (receptance) method: the component couples to the structure at a single DOF.

From the bare structure's fixed-base modes, each damped by its own ratio, two functions of
frequency describe the mounting DOF once and for all:

    A(f) = t + sum_k phi_k (l R)_k f^2 / D_k(f)     absolute acceleration per base acceleration
    G(f) = -sum_k phi_k^2 f^2 / D_k(f)              acceleration per unit force there [1/kg]

(q_k = -(l R)_k a / D_k for base acceleration a, q_k = phi_k F / (omega^2 D_k) for a force F).

with D_k(f) = f_k^2 - f^2 + 2 i zeta_k f_k f. A component of mass m_c on a spring and dashpot
(f_c, zeta_c) pushes back on the mount with -m_c times its own acceleration, so with
N(f) = f_c^2 + 2 i zeta_c f_c f and the component transmissibility T_c = N / (N - f^2):

    mount      y(f) = A(f) / (1 + m_c G(f) T_c(f))
    component  H(f) = T_c(f) y(f) = A(f) N(f) / (N(f) (1 + m_c G(f)) - f^2).

Each (f_c, m_c) point then costs the same few operations per frequency, whatever the number
of modes. The damping differs from the coupled-eigenproblem methods: here the structure's
fixed-base modes and the component's dashpot are damped separately (as a NASTRAN model with
modal damping on the structure and a CDAMP on the component's spring would be), there every
coupled mode gets the same ratio. On the paper truss the two differ by about 1 %.

The mean square is integrated by Gauss-Legendre on log-spaced panels a fraction of the
narrowest half-power width wide, with panel edges at every PSD breakpoint: the rational
integrand is smooth on that scale, so the rule converges fast (see `quadrature_grid`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from randvib_ros.core.damping import Damping
from randvib_ros.core.errors import InputError
from randvib_ros.core.psd import PsdSpec
from randvib_ros.core.spectral import squared_magnitude

PANELS_PER_HALF_WIDTH = 1
"""Log-spaced panels per half-power half-width zeta of the least damped mode [-]."""

POINTS_PER_PANEL = 6
"""Gauss-Legendre points per panel [-]."""

MAX_QUADRATURE_NODES = 1 << 17
"""Most quadrature nodes one receptance evaluation may use [-]: 131072, 16 MiB per array of
complex transfer values for one input and about 1 s of work per point. The node count grows as
1 / zeta_min, so this sets the lightest damping the method accepts (about 3e-4 over the
paper's 1-500 Hz PSD); the modal methods have no such floor."""


@dataclass(frozen=True)
class MountReceptance:
    """
    The bare structure seen from the mounting DOF, tabulated on a quadrature grid.

    Attributes
    ----------
    freq_hz : (F,) float
        Quadrature nodes [Hz].
    weights : (F,) float
        Quadrature weights times the input PSD [(m/s^2)^2] (so sum(w |H|^2) is a mean square).
    base : (n_inputs, F) complex
        A(f): mount absolute acceleration per base acceleration, bare [-].
    accelerance : (F,) complex
        G(f): mount acceleration per unit force at the mount [1/kg].

    """

    freq_hz: np.ndarray
    weights: np.ndarray
    base: np.ndarray
    accelerance: np.ndarray


def quadrature_grid(psd: PsdSpec, zeta_min: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Gauss-Legendre nodes [Hz] and weights [Hz] over the PSD band.

    Panels are log-spaced, zeta_min / `PANELS_PER_HALF_WIDTH` wide in ln f, with edges at the
    PSD breakpoints; `POINTS_PER_PANEL` nodes each.
    """
    nodes, weights = np.polynomial.legendre.leggauss(POINTS_PER_PANEL)
    width = zeta_min / PANELS_PER_HALF_WIDTH
    log_band = np.diff(np.log(psd.freq_hz))
    count = POINTS_PER_PANEL * float(np.sum(np.ceil(log_band / width)))
    if not count <= MAX_QUADRATURE_NODES:
        lowest = POINTS_PER_PANEL * PANELS_PER_HALF_WIDTH * float(np.sum(log_band)) / (
            MAX_QUADRATURE_NODES - POINTS_PER_PANEL * len(log_band))
        step = 10.0 ** (np.floor(np.log10(lowest)) - 1)           # two digits, rounded up
        lowest = float(np.ceil(lowest / step) * step)
        raise InputError(f'damping_ratio must be at least {lowest:.2g} for the receptance method '
                         f'over this PSD band (its quadrature would take {count:.3g} nodes, more '
                         f'than {MAX_QUADRATURE_NODES}), got {zeta_min:g}')
    log_edges = [np.linspace(a, b, max(1, int(np.ceil((b - a) / width))) + 1)[:-1]
                 for a, b in zip(np.log(psd.freq_hz[:-1]), np.log(psd.freq_hz[1:]))]
    edges = np.exp(np.r_[np.concatenate(log_edges), np.log(psd.freq_hz[-1])])
    lo, hi = edges[:-1, None], edges[1:, None]
    f = 0.5 * (lo + hi) + 0.5 * (hi - lo) * nodes
    w = 0.5 * (hi - lo) * weights
    return f.ravel(), w.ravel()


def mount_functions(freq_hz, structure_freq_hz: np.ndarray, mount_shapes: np.ndarray,
                    participation: np.ndarray, rigid_motion: np.ndarray,
                    damping: Damping) -> tuple[np.ndarray, np.ndarray]:
    """
    A(f) per input (n_inputs, F) and G(f) (F,) [1/kg] of the bare structure's mounting DOF.

    Parameters
    ----------
    freq_hz : (F,) float
        Frequencies [Hz].
    structure_freq_hz : (N,) float
        Kept fixed-base frequencies [Hz].
    mount_shapes : (N,) float
        Mode shapes at the mount phi [kg^-1/2].
    participation : (N, n_inputs) float
        l R [kg^1/2] per input.
    rigid_motion : (n_inputs,) float
        t [-].
    damping : Damping
        Modal damping of the structure's modes.

    """
    f = np.asarray(freq_hz, float)
    fk = np.asarray(structure_freq_hz, float)[:, None]
    zk = damping.at(fk)
    modal = f**2 / (fk**2 - f**2 + 2j * zk * fk * f)                   # (N, F)
    phi = np.asarray(mount_shapes, float)
    base = np.asarray(rigid_motion, float)[:, None] + (phi[:, None] * participation).T @ modal
    return base, -(phi**2) @ modal


def mount_matrices(freq_hz, structure_freq_hz: np.ndarray, mount_shapes: np.ndarray,
                   participation: np.ndarray, rigid_motion: np.ndarray,
                   damping: Damping) -> tuple[np.ndarray, np.ndarray]:
    """
    `mount_functions` at k mounting DOFs: A(f) (k, n_inputs, F) and G(f) (k, k, F) [1/kg].

    mount_shapes (k, N) [kg^-1/2] and rigid_motion (k, n_inputs) [-] hold one row per mount;
    G_jl(f) = -sum_k phi_jk phi_lk f^2 / D_k(f) is the acceleration at mount j per unit
    force at mount l.
    """
    f = np.asarray(freq_hz, float)
    fk = np.asarray(structure_freq_hz, float)[:, None]
    modal = f**2 / (fk**2 - f**2 + 2j * damping.at(fk) * fk * f)             # (N, F)
    phi = np.asarray(mount_shapes, float)
    base = (np.asarray(rigid_motion, float)[:, :, None]
            + np.einsum('jk,ki,kf->jif', phi, participation, modal))
    return base, -np.einsum('jk,lk,kf->jlf', phi, phi, modal)


def assembly_response(base: np.ndarray, accelerance: np.ndarray, freq_hz: np.ndarray,
                      component_mass, fc_hz, damping: Damping) -> tuple[np.ndarray, np.ndarray]:
    """
    Components' and mounts' accelerations per base acceleration, k components at once.

    Each component pushes back on its mount with -m_j T_j(f) y_j, so the mounts'
    accelerations y solve (I + G diag(m_j T_j)) y = A at every frequency, and component j
    moves with T_j y_j; with one component this is `component_response`'s A / (1 + m_c G T_c).

    Parameters
    ----------
    base, accelerance : (k, n_inputs, F) and (k, k, F) complex
        A(f) and G(f) [1/kg] of the mounts (`mount_matrices`).
    freq_hz : (F,) float
        Their frequencies [Hz].
    component_mass, fc_hz : (k,) float
        m_j [kg] and f_j [Hz].
    damping : Damping
        Gives each component's dashpot ratio at its f_j.

    Returns
    -------
    (component, mount) : (k, n_inputs, F) complex each.

    """
    f = np.asarray(freq_hz, float)
    fc = np.asarray(fc_hz, float)[:, None]
    numerator = fc**2 + 2j * damping.at(fc) * fc * f                          # (k, F)
    transmissibility = numerator / (numerator - f**2)
    k = len(fc)
    coupling = np.eye(k)[None] + (accelerance * (np.asarray(component_mass, float)[:, None]
                                                 * transmissibility)[None]).transpose(2, 0, 1)
    mount = np.linalg.solve(coupling, base.transpose(2, 0, 1)).transpose(1, 2, 0)
    return transmissibility[:, None, :] * mount, mount


def mount_receptance(structure_freq_hz: np.ndarray, mount_shapes: np.ndarray,
                     participation: np.ndarray, rigid_motion: np.ndarray, damping: Damping,
                     psd: PsdSpec, zeta_min: float) -> MountReceptance:
    """
    Tabulate A(f) and G(f) of the mounting DOF on the quadrature grid of `psd`.

    `zeta_min` [-] is the smallest damping ratio anywhere in the problem, which sets the
    grid; the other arguments are those of `mount_functions`.
    """
    f, w = quadrature_grid(psd, zeta_min)
    base, accelerance = mount_functions(f, structure_freq_hz, mount_shapes, participation,
                                        rigid_motion, damping)
    return MountReceptance(freq_hz=f, weights=w * psd(f), base=base, accelerance=accelerance)


def smallest_damping(structure_freq_hz: np.ndarray, damping: Damping, fc_hz) -> float:
    """The least damping ratio [-] of the structure's modes [Hz] and the components' f_c [Hz]."""
    return float(min(np.min(damping.at(structure_freq_hz)), np.min(damping.at(fc_hz))))


def tabulate_mount(structure: tuple, damping: Damping, psd: PsdSpec,
                   fc_hz) -> MountReceptance:
    """
    `mount_receptance` on the grid that resolves components of these f_c [Hz].

    `structure` is (structure_freq_hz, mount_shapes, participation, rigid_motion) as for
    `mount_functions`; the grid is set by `smallest_damping`.
    """
    return mount_receptance(*structure, damping, psd,
                            smallest_damping(structure[0], damping, fc_hz))


@dataclass(frozen=True)
class ReceptanceTransfer:
    """
    One component's (or its mount's) absolute acceleration per base acceleration.

    Attributes
    ----------
    structure : tuple
        (structure_freq_hz, mount_shapes, participation, rigid_motion) as for
        `mount_functions`.
    damping : Damping
        Structure modal damping and the component's dashpot ratio.
    component_mass : float
        m_c [kg].
    fc_hz : float
        f_c [Hz].
    part : str
        'component' or 'mount'.

    """

    structure: tuple
    damping: Damping
    component_mass: float
    fc_hz: float
    part: str

    def __call__(self, freq_hz) -> np.ndarray:
        """Evaluate at `freq_hz` (F,) [Hz]: shape (n_inputs, F) complex."""
        f = np.asarray(freq_hz, float)
        base, accelerance = mount_functions(f, *self.structure, self.damping)
        mount = MountReceptance(f, np.ones_like(f), base, accelerance)
        component, mount_accel = component_response(mount, [self.component_mass],
                                                    [self.fc_hz], self.damping)
        return (component if self.part == 'component' else mount_accel)[0]

    def power(self, freq_hz) -> np.ndarray:
        """|H|^2 at `freq_hz` (F,) [Hz]: shape (n_inputs, F) float."""
        return squared_magnitude(self(freq_hz))

    def moment(self, psd: PsdSpec, order: int = 0) -> float:
        """Int f^order |H|^2 S df summed over the inputs, on the quadrature grid."""
        f, w = quadrature_grid(psd, smallest_damping(self.structure[0], self.damping,
                                                     self.fc_hz))
        return float((np.abs(self(f)) ** 2).sum(axis=0) @ (w * f**order * psd(f)))


def component_response(mount: MountReceptance, component_mass, fc_hz,
                       damping: Damping) -> tuple[np.ndarray, np.ndarray]:
    """
    Component and mount accelerations per base acceleration on the grid.

    Parameters
    ----------
    mount : MountReceptance
        The structure at the mounting DOF.
    component_mass, fc_hz : (P,) float
        m_c [kg] and f_c [Hz] of each component.
    damping : Damping
        Gives the component's dashpot ratio zeta_c at f_c.

    Returns
    -------
    (component, mount) : (P, n_inputs, F) complex each.

    """
    f = mount.freq_hz
    fc = np.asarray(fc_hz, float)[:, None]
    m = np.asarray(component_mass, float)[:, None]
    numerator = fc**2 + 2j * damping.at(fc) * fc * f                     # N(f), (P, F)
    denominator = numerator * (1 + m * mount.accelerance) - f**2
    component = mount.base[None] * (numerator / denominator)[:, None, :]
    mount_accel = mount.base[None] * ((numerator - f**2) / denominator)[:, None, :]
    return component, mount_accel


def component_mean_square(mount: MountReceptance, component_mass, fc_hz,
                          damping: Damping) -> np.ndarray:
    """
    Mean square of the component's absolute acceleration [(m/s^2)^2], shape (P,).

    Summed over the uncorrelated inputs. In real arithmetic, with N = a + i b f
    (a = f_c^2, b = 2 zeta_c f_c) and 1 + m_c G = g_r + i g_i, the gain is
    |N|^2 / |N (1 + m_c G) - f^2|^2: about fifteen floating-point operations per point and
    grid frequency, done in place.
    """
    f = mount.freq_hz
    fc = np.asarray(fc_hz, float)[:, None]
    m = np.asarray(component_mass, float)[:, None]
    a = fc**2
    bf = (2 * damping.at(fc) * fc) * f                                   # (P, F)
    g_r = m * mount.accelerance.real
    g_r += 1.0
    g_i = m * mount.accelerance.imag
    d_r = a * g_r
    d_r -= bf * g_i
    d_r -= f**2
    d_i = a * g_i
    d_i += bf * g_r
    np.square(d_r, out=d_r)
    np.square(d_i, out=d_i)
    d_r += d_i                                                           # |D|^2
    np.square(bf, out=bf)
    bf += a**2                                                           # |N|^2
    bf /= d_r
    drive = (np.abs(mount.base) ** 2).sum(axis=0) * mount.weights       # (F,)
    return bf @ drive
