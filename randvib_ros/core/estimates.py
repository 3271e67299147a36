"""Closed-form estimates beside the coupled method: Miles, the light-component asymptote, peaks."""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import scipy.optimize

from randvib_ros.core.damping import quality_factor
from randvib_ros.core.errors import InputError, show
from randvib_ros.core.spectral import integrate_adaptive

EULER_GAMMA = 0.5772156649015329


def miles_rms(freq_hz: float, psd_level: float, quality_factor: float) -> float:
    """
    Miles' equation (Eq. 1): RMS acceleration of an SDOF on white noise.

    Parameters
    ----------
    freq_hz : float
        Natural frequency f_n [Hz].
    psd_level : float
        Input acceleration PSD at f_n [(m/s^2)^2/Hz] (or [g^2/Hz] for a result in g).
    quality_factor : float
        Q = 1 / (2 zeta) [-].

    Returns
    -------
    float
        sqrt(pi / 2 * f_n * S(f_n) * Q) [m/s^2] (or [g]).

    """
    return math.sqrt(math.pi / 2 * freq_hz * psd_level * quality_factor)


def sdof_transmissibility(freq_hz, natural_freq_hz: float, zeta: float) -> np.ndarray:
    """
    Absolute-acceleration transmissibility of a base-excited SDOF [-].

    T(f) = (f_n^2 + 2 i zeta f f_n) / (f_n^2 - f^2 + 2 i zeta f f_n).
    """
    f = np.asarray(freq_hz, dtype=float)
    numerator = natural_freq_hz**2 + 2j * zeta * f * natural_freq_hz
    return numerator / (natural_freq_hz**2 - f**2 + 2j * zeta * f * natural_freq_hz)


def tuned_amplification(zeta: float) -> tuple[float, float]:
    """
    Effective amplification Q_eff,TC of a light component tuned to an SDOF structure mode.

    Q_eff,TC = sigma_delta / sigma_yc for mu -> 0 on white noise, with sigma_yc from Miles'
    equation (as the paper's Sec. III.B uses it) and sigma_delta exact: the component is
    driven through the mount's transmissibility T_1 and its own T_c,

        Q_eff^2 = max over f_c of int |T_1(f) T_c(f)|^2 df / (pi f_1 Q / 2).

    Parameters
    ----------
    zeta : float
        Damping ratio of both the structure mode and the component [-].

    Returns
    -------
    (q_eff, tuning) : float, float
        The amplification [-] and the f_c / f_1 where it is largest [-]. At zeta = 0.05 this
        gives 7.18 at f_c / f_1 = 1.003, the 7.2 the paper quotes from its Ref. 7.

    """
    edges = np.unique(np.r_[np.linspace(0.0, 3.0, 121), np.geomspace(3.0, 1e4, 60)])
    miles_area = np.pi / (4 * zeta)                       # pi f_1 Q / 2 with f_1 = 1

    def negative_square(tuning):
        def integrand(f):
            return np.abs(sdof_transmissibility(f, 1.0, zeta)
                          * sdof_transmissibility(f, tuning, zeta)) ** 2
        return -integrate_adaptive(integrand, edges, rtol=1e-10)

    best = scipy.optimize.minimize_scalar(negative_square, bounds=(1 - 3 * zeta, 1 + 3 * zeta),
                                          method='bounded', options={'xatol': 1e-6})
    return float(np.sqrt(-best.fun / miles_area)), float(best.x)


@dataclass(frozen=True)
class LightComponentAsymptote:
    """
    The mu -> 0 limit of the envelope when one structure mode dominates (Sec. III.B).

    Attributes
    ----------
    mode_number : int
        1-based number of the dominant mode.
    mount_shape : float
        Its mass-normalised shape at the mounting DOF Phi_yc,1 [kg^-1/2].
    effective_mass : float
        Its effective mass along the excitation M_eff,1 [kg].
    mount_rms : float
        sigma_yc = |Phi| sqrt(M_eff) sqrt(pi f_1 S(f_1) Q / 2), in the PSD's units' root.
    tuned_amplification : float
        Q_eff,TC [-].
    component_rms : float
        Q_eff,TC * sigma_yc, the asymptote.

    """

    mode_number: int
    mount_shape: float
    effective_mass: float
    mount_rms: float
    tuned_amplification: float

    @property
    def component_rms(self) -> float:
        """The envelope's asymptote for a very light component."""
        return self.tuned_amplification * self.mount_rms


def light_component_asymptote(frequency_hz: float, mount_shape: float, participation: float,
                              psd_level: float, zeta: float,
                              mode_number: int) -> LightComponentAsymptote:
    """
    Sec. III.B's estimate for one dominant mode.

    Parameters
    ----------
    frequency_hz : float
        f_1 of the dominant mode [Hz].
    mount_shape : float
        Phi_yc,1 [kg^-1/2].
    participation : float
        l_1 along the excitation [kg^1/2]; M_eff,1 = l_1^2 [kg].
    psd_level : float
        S(f_1) [(m/s^2)^2/Hz].
    zeta : float
        Damping ratio [-], Q = 1 / (2 zeta).
    mode_number : int
        1-based number recorded in the result.

    """
    if psd_level <= 0:
        raise InputError('dominant mode frequency must lie in the PSD band, '
                         f'got {show(frequency_hz)} Hz')
    effective_mass = participation**2
    mount_rms = abs(mount_shape) * np.sqrt(effective_mass) * miles_rms(
        frequency_hz, psd_level, quality_factor(zeta))
    return LightComponentAsymptote(mode_number, float(mount_shape), float(effective_mass),
                                   float(mount_rms), tuned_amplification(zeta)[0])


def expected_peak_factor(zero_crossing_rate_hz: float, duration_s: float) -> float:
    """
    Davenport's expected largest peak of a stationary Gaussian process, in sigmas [-].

    sqrt(2 ln(nu T)) + gamma / sqrt(2 ln(nu T)), with nu the rate of zero up-crossings [Hz]
    and T the duration [s]; Rayleigh-distributed peaks, valid for nu T well above 1.
    """
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise InputError(f'duration must be positive [s], got {show(duration_s)}')
    cycles = zero_crossing_rate_hz * duration_s
    if cycles <= math.e:
        return 1.0
    root = math.sqrt(2 * math.log(cycles))
    return float(root + EULER_GAMMA / root)
