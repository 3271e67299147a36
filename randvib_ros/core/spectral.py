"""
Modal transfer functions and their exact mean square over a PSD.

A response of a damped modal model to base acceleration is a rational function of frequency,

    H(f) = h0 + sum_j (a_j + b_j f + c_j f^2) / (f_j^2 - f^2 + 2 i zeta_j f_j f),

written here in Hz (the same ratio as in rad/s). Its mean square over a one-sided PSD,
sigma^2 = int |H(f)|^2 S(f) df, is integrated in closed form on every flat segment of the PSD
(partial fractions in the complex poles; each term is a logarithm) and by adaptive
Gauss-Legendre quadrature, refined around every pole, on sloped segments, where a power law
times a rational function has no elementary integral. No user-chosen grid is involved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from randvib_ros.core.psd import PsdSpec

QUADRATURE_RTOL = 1e-10
"""Relative tolerance of the adaptive quadrature on sloped PSD segments [-]."""

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(10)


@dataclass(frozen=True)
class ModalTransfer:
    """
    A rational transfer function in modal form, possibly a batch of them.

    Attributes
    ----------
    constant : (...,) complex
        Frequency-independent term h0 [-].
    numerators : (..., J, 3) complex
        Coefficients (a_j, b_j, c_j) of each mode's numerator in powers of f [Hz].
    freq_hz : (..., J) float
        Natural frequencies f_j [Hz].
    zeta : (..., J) float
        Modal damping ratios [-], each in (0, 1).

    """

    constant: np.ndarray
    numerators: np.ndarray
    freq_hz: np.ndarray
    zeta: np.ndarray

    def __call__(self, freq_hz) -> np.ndarray:
        """Evaluate H at `freq_hz` (n,) [Hz]: shape (..., n) complex."""
        f = np.asarray(freq_hz, dtype=float)
        fj = self.freq_hz[..., None]
        denominator = fj**2 - f**2 + 2j * self.zeta[..., None] * fj * f
        a, b, c = (self.numerators[..., k, None] for k in range(3))
        return self.constant[..., None] + ((a + b * f + c * f**2) / denominator).sum(axis=-2)

    def pole_residue(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Partial fractions H(f) = h + sum_k r_k / (f - p_k): (h, poles, residues).

        Each mode contributes the poles p = f_j (+-sqrt(1 - zeta^2) + i zeta), all in the upper
        half plane, so that no pole of H or of conj(H) lies on the real axis.
        """
        a, b, c = (self.numerators[..., k] for k in range(3))
        fj, z = self.freq_hz, self.zeta
        root = np.sqrt(1 - z**2)
        p1 = fj * (root + 1j * z)
        p2 = fj * (-root + 1j * z)
        alpha = a + c * fj**2
        beta = b + 2j * z * c * fj
        r1 = -(alpha + beta * p1) / (p1 - p2)
        r2 = -(alpha + beta * p2) / (p2 - p1)
        constant = self.constant - c.sum(axis=-1)
        return (constant, np.concatenate([p1, p2], axis=-1), np.concatenate([r1, r2], axis=-1))


def integral_abs2(transfer: ModalTransfer, f_lo: float, f_hi: float) -> np.ndarray:
    """
    Exact integral of |H(f)|^2 over [f_lo, f_hi] [Hz]: shape (...,).

    Notes
    -----
    With H = h + sum_k r_k / (f - p_k) and L_k = log((f_hi - p_k) / (f_lo - p_k)),

        int |H|^2 df = |h|^2 (f_hi - f_lo) + 2 Re(conj(h) sum_k r_k L_k)
                       + Re sum_k sum_m r_k conj(r_m) (L_k - conj(L_m)) / (p_k - conj(p_m)).

    f - p_k stays in the lower half plane along the real axis, so the principal logarithm
    is continuous over the band.

    """
    h, poles, residues = transfer.pole_residue()
    logs = np.log((f_hi - poles) / (f_lo - poles))
    cross = (residues[..., :, None] * residues[..., None, :].conj()
             * (logs[..., :, None] - logs[..., None, :].conj())
             / (poles[..., :, None] - poles[..., None, :].conj()))
    total = (np.abs(h) ** 2 * (f_hi - f_lo)
             + 2 * (h.conj() * (residues * logs).sum(axis=-1)).real
             + cross.sum(axis=(-2, -1)).real)
    return total


def spectral_moment(transfer: ModalTransfer, psd: PsdSpec, order: int = 0) -> np.ndarray:
    """
    Moment int f^order |H(f)|^2 S(f) df of the response over the PSD band.

    Parameters
    ----------
    transfer : ModalTransfer
        Response per unit base acceleration [-].
    psd : PsdSpec
        Input spectrum [(m/s^2)^2/Hz].
    order : int
        0 gives the mean square [(m/s^2)^2]; 2 gives [(m/s^2)^2 Hz^2].

    Returns
    -------
    (...,) float

    """
    batch_shape = transfer.constant.shape
    total = np.zeros(batch_shape)
    exponents = psd.exponents
    for k, (f_lo, f_hi) in enumerate(zip(psd.freq_hz[:-1], psd.freq_hz[1:])):
        if order == 0 and exponents[k] == 0.0:
            total += psd.level[k] * integral_abs2(transfer, f_lo, f_hi)
            continue
        for index in np.ndindex(batch_shape):
            one = ModalTransfer(transfer.constant[index], transfer.numerators[index],
                                transfer.freq_hz[index], transfer.zeta[index])

            def integrand(f, one=one):
                return f**order * np.abs(one(f)) ** 2 * psd(f)

            edges = _resonance_edges(one.freq_hz, one.zeta, f_lo, f_hi)
            total[index] += integrate_adaptive(integrand, edges)
    return total


def integrate_adaptive(func, edges: np.ndarray, rtol: float = QUADRATURE_RTOL,
                       max_panels: int = 20000) -> float:
    """Integrate a smooth vectorised `func` over consecutive panels `edges`.

    Each panel is integrated by 10-point Gauss-Legendre on the whole and on its two halves;
    panels whose two estimates differ by more than their share of `rtol` (or than rounding
    can resolve) are bisected, until every panel passes; the halves' sum is kept, so the
    error is well below the estimate. At most `max_panels` panels are refined at once, which
    bounds memory whatever the tolerance asked.
    """
    lo, hi = np.asarray(edges[:-1], float), np.asarray(edges[1:], float)
    span = hi[-1] - lo[0]
    whole = _gauss(func, lo, hi)
    accepted = 0.0
    rounding = 64 * np.finfo(float).eps
    while True:
        mid = 0.5 * (lo + hi)
        left, right = _gauss(func, lo, mid), _gauss(func, mid, hi)
        halves = left + right
        scale = abs(accepted + halves.sum()) or 1.0
        error = np.abs(halves - whole)
        done = ((error <= rtol * scale * (hi - lo) / span)
                | (error <= rounding * (np.abs(left) + np.abs(right)))
                | (mid <= lo) | (mid >= hi))
        if 2 * np.count_nonzero(~done) > max_panels:
            done[:] = True                  # tolerance out of reach: keep the best estimate
        accepted += halves[done].sum()
        if done.all():
            return float(accepted)
        keep = ~done
        lo, mid, hi = lo[keep], mid[keep], hi[keep]
        whole = np.concatenate([left[keep], right[keep]])
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])


def _gauss(func, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """10-point Gauss-Legendre integral of `func` on each panel [lo, hi]."""
    half = 0.5 * (hi - lo)
    points = (0.5 * (hi + lo))[:, None] + half[:, None] * _GAUSS_NODES
    values = func(points.ravel()).reshape(points.shape)
    return half * (values @ _GAUSS_WEIGHTS)


def _resonance_edges(freq_hz: np.ndarray, zeta: np.ndarray, f_lo: float,
                     f_hi: float) -> np.ndarray:
    """Panel edges over [f_lo, f_hi] at each resonance and a few half-power widths around it."""
    widths = np.array([-8.0, -2.0, -0.5, 0.0, 0.5, 2.0, 8.0])
    marks = (freq_hz[:, None] * (1 + np.outer(zeta, widths))).ravel()
    inside = marks[(marks > f_lo) & (marks < f_hi)]
    return np.unique(np.concatenate([[f_lo, f_hi], inside]))
