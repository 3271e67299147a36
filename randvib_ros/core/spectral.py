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

import numba
import numpy as np

from randvib_ros.core.psd import PsdSpec

QUADRATURE_RTOL = 1e-10
"""Relative tolerance of the adaptive quadrature on sloped PSD segments [-]."""

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(10)


@dataclass(frozen=True)
class ModalTransfer:
    """
    A rational transfer function in modal form, possibly a batch of them.

    It is a real system's transfer, H(-f) = conj H(f), as every response of a damped
    structure to base motion is: h0, a_j and c_j real, b_j imaginary. The closed-form
    moments rely on it (`pole_residue`).

    Attributes
    ----------
    constant : (...,) complex
        Frequency-independent term h0 [-].
    numerators : (..., J, 3) complex
        Coefficients (a_j, b_j, c_j) of each mode's numerator in powers of f [Hz].
    freq_hz : (..., J) float
        Natural frequencies f_j [Hz]; any shape that broadcasts against the numerators'
        (J,) when the whole batch shares its modes.
    zeta : (..., J) float
        Modal damping ratios [-], each in (0, 1); broadcast like `freq_hz`.

    """

    constant: np.ndarray
    numerators: np.ndarray
    freq_hz: np.ndarray
    zeta: np.ndarray

    def __call__(self, freq_hz) -> np.ndarray:
        """Evaluate H at `freq_hz` (n,) [Hz]: shape (..., n) complex."""
        f = np.ascontiguousarray(np.atleast_1d(np.asarray(freq_hz, dtype=float)))
        constant, numerators, fj, zeta = self._rows()
        return _evaluate_rows(constant, numerators, fj, zeta, f).reshape(
            self.constant.shape + f.shape)

    def _rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        The batch flattened for the compiled loops.

        constant (R,), numerators (R, J, 3), and f_j [Hz] and zeta as (1, J) when the batch
        shares its modes, else (R, J).
        """
        j = self.numerators.shape[-2]
        shared = self.shared_modes()
        if shared is not None:
            fj, zeta = shared[0][None, :], shared[1][None, :]
        else:
            rows = self.numerators.shape[:-1]
            fj = np.broadcast_to(self.freq_hz, rows).reshape(-1, j)
            zeta = np.broadcast_to(self.zeta, rows).reshape(-1, j)
        return (np.ascontiguousarray(self.constant, complex).reshape(-1),
                np.ascontiguousarray(self.numerators, complex).reshape(-1, j, 3),
                np.ascontiguousarray(fj, float), np.ascontiguousarray(zeta, float))

    def shared_modes(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(f_j [Hz], zeta_j) as (J,) arrays when every batch element has the same modes."""
        fj, zeta = self.freq_hz, self.zeta
        j = fj.shape[-1]
        if fj.size == j and zeta.size == j:                # one row, broadcast by design
            return fj.reshape(j), zeta.reshape(j)
        fj = np.broadcast_to(fj, np.broadcast_shapes(fj.shape, zeta.shape))
        zeta = np.broadcast_to(zeta, fj.shape)
        first = (0,) * (fj.ndim - 1)
        if np.all(fj == fj[first]) and np.all(zeta == zeta[first]):
            return fj[first], zeta[first]
        return None

    def __getitem__(self, index) -> ModalTransfer:
        """The transfers at `index` of the leading batch axis."""
        shape = self.numerators.shape[:-1]
        return ModalTransfer(self.constant[index], self.numerators[index],
                             np.broadcast_to(self.freq_hz, shape)[index],
                             np.broadcast_to(self.zeta, shape)[index])

    def __iter__(self):
        """The transfers along the leading batch axis (`a, b = transfer`)."""
        return (self[k] for k in range(self.numerators.shape[0]))

    def reshape(self, *shape) -> ModalTransfer:
        """The same transfers with batch shape `shape`."""
        j = self.freq_hz.shape[-1]
        return ModalTransfer(self.constant.reshape(*shape),
                             self.numerators.reshape(*shape, j, 3),
                             np.broadcast_to(self.freq_hz, self.numerators.shape[:-1])
                             .reshape(*shape, j),
                             np.broadcast_to(self.zeta, self.numerators.shape[:-1])
                             .reshape(*shape, j))

    def take(self, rows: np.ndarray) -> ModalTransfer:
        """Rows `rows` of a flat (1-D batch) transfer."""
        return ModalTransfer(self.constant[rows], self.numerators[rows], self.freq_hz[rows],
                             self.zeta[rows])

    def at_rows(self, freq_hz: np.ndarray) -> np.ndarray:
        """Evaluate row i of a flat transfer at freq_hz[i, :] [Hz]: shape of `freq_hz`."""
        f = np.asarray(freq_hz, float)[:, None, :]
        fj = self.freq_hz[..., None]
        denominator = fj**2 - f**2 + 2j * self.zeta[..., None] * fj * f
        a, b, c = (self.numerators[..., k, None] for k in range(3))
        return self.constant[:, None] + ((a + b * f + c * f**2) / denominator).sum(axis=1)

    def pole_residue(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Partial fractions H(f) = h + sum_k [r_k / (f - p_k) - conj(r_k) / (f + conj(p_k))].

        Returns (h, p, r). Each mode contributes the pole p = f_j (sqrt(1 - zeta^2) + i zeta)
        and its mirror image -conj(p), both in the upper half plane, so that no pole of H or
        of conj(H) lies on the real axis; the mirror's residue -conj(r) follows from
        H(-f) = conj(H(f)). When the whole batch shares its modes the poles come once, shape
        (J,), for every row's residues.
        """
        constant, numerators, fj, zeta = self._rows()
        c_sum, poles, residues = _partial_fraction_rows(numerators, fj, zeta)
        batch, j = self.constant.shape, numerators.shape[1]
        return ((constant - c_sum).reshape(batch),
                poles[0] if len(poles) == 1 else poles.reshape(batch + (j,)),
                residues.reshape(batch + (j,)))


def squared_magnitude(values: np.ndarray) -> np.ndarray:
    """|values|^2 of a complex array, without the square root of `np.abs`."""
    return values.real**2 + values.imag**2


def integral_abs2(transfer: ModalTransfer, f_lo: float, f_hi: float) -> np.ndarray:
    """
    Exact integral of |H(f)|^2 over [f_lo, f_hi] [Hz]: shape (...,).

    Notes
    -----
    With H = h + sum_k r_k / (f - p_k) and L_k = log((f_hi - p_k) / (f_lo - p_k)),

        int |H|^2 df = |h|^2 (f_hi - f_lo) + 2 Re(conj(h) sum_k r_k L_k)
                       + Re sum_k sum_m r_k conj(r_m) (L_k - conj(L_m)) / (p_k - conj(p_m)),

    and the double sum equals 2 Re sum_k r_k L_k conj(s(conj p_k)), s(z) = sum_m r_m / (z - p_m).

    f - p_k stays in the lower half plane along the real axis, so the principal logarithm
    is continuous over the band.

    """
    return _closed_form_moments(transfer.pole_residue(), f_lo, f_hi, (0,))[0]


def integral_f2_abs2(transfer: ModalTransfer, f_lo: float, f_hi: float) -> np.ndarray:
    """
    Exact integral of f^2 |H(f)|^2 over [f_lo, f_hi] [Hz^3]: shape (...,).

    Notes
    -----
    f H = h f + G(f) with G = sum_k r_k + sum_k r_k p_k / (f - p_k), since
    f / (f - p) = 1 + p / (f - p); so int f^2 |H|^2 = |h|^2 (f_hi^3 - f_lo^3) / 3
    + 2 Re(conj(h) int f G) + int |G|^2, the last by `integral_abs2`'s formula.

    """
    return _closed_form_moments(transfer.pole_residue(), f_lo, f_hi, (2,))[0]


def _closed_form_moments(partial, f_lo: float, f_hi: float, orders) -> list[np.ndarray]:
    """
    Integrals of f^order |H|^2 over [f_lo, f_hi] for H in partial fractions (h, p, r).

    The logarithms and the Cauchy matrices are formed once for all the orders (and once for
    the whole batch when its poles are shared), in compiled loops (`_moment_rows`).

    Notes
    -----
    A partial-fraction sum h + sum_k [r_k / (f - p_k) + sign conj(r_k) / (f + conj p_k)] has
    s(conj p_k) = sum_m A_km r_m + sign B_km conj(r_m), with A_km = 1 / (conj p_k - p_m) and
    B_km = 1 / (conj p_k + conj p_m), and s(-p_k) = -sign conj(s(conj p_k)); so the double
    sum of `integral_abs2` needs two J x J Cauchy matrices, not one 2J x 2J. H has
    sign = -1 (H(-f) = conj H(f)); the G of `integral_f2_abs2` has residues r p and sign +1.

    """
    h, poles, residues = partial
    batch, j = residues.shape[:-1], residues.shape[-1]
    poles = poles[None, :] if poles.ndim == 1 else np.broadcast_to(poles, batch + (j,))
    moments = _moment_rows(
        np.ascontiguousarray(np.broadcast_to(h, batch), complex).reshape(-1),
        np.ascontiguousarray(poles, complex).reshape(-1, j),
        np.ascontiguousarray(residues, complex).reshape(-1, j),
        float(f_lo), float(f_hi), 0 in orders, 2 in orders)
    return [moments[0 if order == 0 else 1].reshape(batch) for order in orders]


@numba.njit(cache=True, nogil=True)
def _partial_fraction_rows(numerators, fj, zeta):
    """
    `ModalTransfer.pole_residue` of rows: (sum_j c_j (R,), poles (1 or R, J), residues (R, J)).

    (a + b f + c f^2) / D = -c + (alpha + beta f) / D with alpha = a + c f_j^2 and
    beta = b + 2 i zeta c f_j, and D = -(f - p)(f + conj p), p = f_j (sqrt(1 - zeta^2) + i zeta).
    """
    rows, modes = numerators.shape[0], numerators.shape[1]
    poles = np.empty(fj.shape, np.complex128)
    roots = np.empty(fj.shape)
    for q in range(fj.shape[0]):
        for k in range(modes):
            roots[q, k] = np.sqrt(1.0 - zeta[q, k] * zeta[q, k])
            poles[q, k] = fj[q, k] * complex(roots[q, k], zeta[q, k])
    residues = np.empty((rows, modes), np.complex128)
    c_sum = np.zeros(rows, np.complex128)
    for r in range(rows):
        q = 0 if fj.shape[0] == 1 else r
        for k in range(modes):
            a, b, c = numerators[r, k, 0], numerators[r, k, 1], numerators[r, k, 2]
            alpha = a + c * fj[q, k] * fj[q, k]
            beta = b + 2j * zeta[q, k] * c * fj[q, k]
            residues[r, k] = -(alpha + beta * poles[q, k]) / (2.0 * fj[q, k] * roots[q, k])
            c_sum[r] += c
    return c_sum, poles, residues


@numba.njit(cache=True, nogil=True)
def _evaluate_rows(constant, numerators, fj, zeta, f):
    """
    H of each row at each f: constant (R,), numerators (R, J, 3), f_j and zeta (1 or R, J).

    One row of f_j and zeta is shared by every row of numerators. Each power of f is summed
    over the modes, then applied; powers whose coefficients all vanish are skipped, and real
    coefficients are multiplied in real arithmetic ('modal' has only real c_j).
    """
    rows, modes = numerators.shape[0], numerators.shape[1]
    shared = fj.shape[0] == 1
    real = numerators.real.copy()
    imag = numerators.imag.copy()
    used = np.zeros(3, np.bool_)
    complex_used = np.zeros(3, np.bool_)
    for p in range(3):
        used[p] = np.any(numerators[:, :, p] != 0)
        complex_used[p] = np.any(imag[:, :, p] != 0)
    out = np.empty((rows, len(f)), np.complex128)
    inverse_re = np.empty(modes)
    inverse_im = np.empty(modes)
    for i in range(len(f)):
        fi = f[i]
        for r in range(rows):
            if r == 0 or not shared:
                q = 0 if shared else r
                for k in range(modes):            # 1 / (a + i b) = (a - i b) / (a^2 + b^2)
                    a = fj[q, k] * fj[q, k] - fi * fi
                    b = 2.0 * zeta[q, k] * fj[q, k] * fi
                    scale = 1.0 / (a * a + b * b)
                    inverse_re[k] = a * scale
                    inverse_im[k] = -b * scale
            total = constant[r]
            power = 1.0
            for p in range(3):
                if used[p]:
                    sum_re = 0.0
                    sum_im = 0.0
                    for k in range(modes):
                        sum_re += real[r, k, p] * inverse_re[k]
                        sum_im += real[r, k, p] * inverse_im[k]
                    if complex_used[p]:
                        for k in range(modes):
                            sum_re -= imag[r, k, p] * inverse_im[k]
                            sum_im += imag[r, k, p] * inverse_re[k]
                    total += complex(sum_re, sum_im) * power
                power *= fi
            out[r, i] = total
    return out


@numba.njit(cache=True, nogil=True)
def _mirrored_abs2(h, residues, sign, s_at_conj, logs, mirror_logs, width):
    """The integral of |h + sum r / (f - p) + sign conj(r) / (f + conj p)|^2 over the band."""
    linear = 0j
    double = 0j
    for k in range(len(residues)):
        r_log = residues[k] * logs[k]
        mirror_r_log = residues[k].conjugate() * mirror_logs[k]
        linear += r_log + sign * mirror_r_log
        double += r_log * s_at_conj[k].conjugate() - mirror_r_log * s_at_conj[k]
    return ((h.real * h.real + h.imag * h.imag) * width + 2.0 * (h.conjugate() * linear).real
            + 2.0 * double.real)


@numba.njit(cache=True, nogil=True)
def _moment_rows(h, poles, residues, f_lo, f_hi, order_0, order_2):
    """Moments of order 0 and 2 (rows 0 and 1 of the result) of each row's partial fractions."""
    rows, modes = residues.shape
    shared = poles.shape[0] == 1
    width = f_hi - f_lo
    out = np.zeros((2, rows))
    logs = np.empty(modes, np.complex128)
    mirror_logs = np.empty(modes, np.complex128)
    weighted = np.empty(modes, np.complex128)
    s_0 = np.empty(modes, np.complex128)
    s_2 = np.empty(modes, np.complex128)
    for r in range(rows):
        q = 0 if shared else r
        if r == 0 or not shared:
            for k in range(modes):
                p = poles[q, k]
                logs[k] = np.log((f_hi - p) / (f_lo - p))
                mirror_logs[k] = np.log((f_hi + p.conjugate()) / (f_lo + p.conjugate()))
        res = residues[r]
        c = 0j
        for k in range(modes):
            weighted[k] = res[k] * poles[q, k]
            c += res[k] - res[k].conjugate()
        for k in range(modes):
            pk = poles[q, k].conjugate()
            acc_0 = 0j
            acc_2 = 0j
            for m in range(modes):
                a = 1.0 / (pk - poles[q, m])
                b = 1.0 / (pk + poles[q, m].conjugate())
                acc_0 += a * res[m] - b * res[m].conjugate()                # sign -1
                if order_2:
                    acc_2 += a * weighted[m] + b * weighted[m].conjugate()  # sign +1
            s_0[k] = acc_0
            s_2[k] = acc_2
        hr = h[r]
        if order_0:
            out[0, r] = _mirrored_abs2(hr, res, -1.0, s_0, logs, mirror_logs, width)
        if order_2:
            f_g = c * (f_hi * f_hi - f_lo * f_lo) / 2.0
            for k in range(modes):
                p = poles[q, k]
                f_g += (weighted[k] * (width + p * logs[k])
                        + weighted[k].conjugate() * (width - p.conjugate() * mirror_logs[k]))
            out[1, r] = ((hr.real * hr.real + hr.imag * hr.imag) * (f_hi**3 - f_lo**3) / 3.0
                         + 2.0 * (hr.conjugate() * f_g).real
                         + _mirrored_abs2(c, weighted, 1.0, s_2, logs, mirror_logs, width))
    return out


def spectral_moment(transfer: ModalTransfer, psd: PsdSpec, order: int = 0) -> np.ndarray:
    """
    Moment int f^order |H(f)|^2 S(f) df of the response over the PSD band.

    Parameters
    ----------
    transfer : ModalTransfer
        Response per unit base acceleration [-], any batch shape.
    psd : PsdSpec
        Input spectrum [(m/s^2)^2/Hz].
    order : int
        0 gives the mean square [(m/s^2)^2]; 2 gives [(m/s^2)^2 Hz^2].

    Returns
    -------
    (...,) float
        One value per batch element.

    """
    return spectral_moments(transfer, psd, (order,))[0]


def spectral_moments(transfer: ModalTransfer, psd: PsdSpec,
                     orders: tuple[int, ...] = (0, 2)) -> np.ndarray:
    """`spectral_moment` for each of `orders` at once: shape (len(orders), ...)."""
    batch_shape = transfer.numerators.shape[:-2]
    totals = np.zeros((len(orders),) + batch_shape)
    exponents = psd.exponents
    flat = None                   # the batch as rows, for the quadrature of sloped segments
    closed = [row for row, order in enumerate(orders) if order in CLOSED_FORM_ORDERS]
    partial = None                # the partial fractions, shared by every flat segment
    for k, (f_lo, f_hi) in enumerate(zip(psd.freq_hz[:-1], psd.freq_hz[1:])):
        flat_segment = exponents[k] == 0.0
        if flat_segment and closed:
            partial = transfer.pole_residue() if partial is None else partial
            exact = _closed_form_moments(partial, f_lo, f_hi, [orders[r] for r in closed])
            for row, value in zip(closed, exact):
                totals[row] += psd.level[k] * value
        for row, order in enumerate(orders):
            if flat_segment and row in closed:
                continue
            flat = transfer.reshape(-1) if flat is None else flat
            lo, hi, owner = _resonance_panels(flat.freq_hz, flat.zeta, f_lo, f_hi)

            def integrand(rows, f, order=order, flat=flat):
                return f**order * squared_magnitude(flat.take(rows).at_rows(f)) * psd(f)

            totals[row] += integrate_panels(integrand, lo, hi, owner,
                                            flat.constant.shape[0]).reshape(batch_shape)
    return totals


def integrate_adaptive(func, edges: np.ndarray, rtol: float = QUADRATURE_RTOL,
                       max_panels: int = 20000) -> float:
    """Integrate a smooth vectorised `func(f)` over consecutive panels `edges`."""
    edges = np.asarray(edges, float)
    lo, hi = edges[:-1], edges[1:]
    def by_rows(rows, f):
        return func(f.ravel()).reshape(f.shape)

    return float(integrate_panels(by_rows, lo, hi, np.zeros(len(lo), int), 1, rtol,
                                  max_panels)[0])


def integrate_panels(func, lo: np.ndarray, hi: np.ndarray, owner: np.ndarray, n_owners: int,
                     rtol: float = QUADRATURE_RTOL, max_panels: int = 200000) -> np.ndarray:
    """
    Integrate many functions at once, each over its own panels, adaptively.

    Parameters
    ----------
    func : callable(rows, f) -> values
        rows (n,) int and f (n, k) float: the integrand of function rows[i] at f[i, :].
    lo, hi : (n_panels,) float
        Panel bounds; together a function's panels cover its interval.
    owner : (n_panels,) int
        Which function each panel belongs to, 0 .. n_owners - 1.
    n_owners : int
        Number of functions.
    rtol : float
        Relative tolerance per function [-].
    max_panels : int
        Most panels refined at once, which bounds memory whatever the tolerance asked.

    Returns
    -------
    (n_owners,) float

    Notes
    -----
    Each panel is integrated by 10-point Gauss-Legendre on the whole and on its two halves;
    panels whose two estimates differ by more than their share of `rtol` (or than rounding
    can resolve) are bisected until every panel passes; the halves' sum is kept, so the
    error is well below the estimate.

    """
    lo, hi, owner = np.asarray(lo, float), np.asarray(hi, float), np.asarray(owner)
    span = (np.bincount(owner, weights=hi - lo, minlength=n_owners))[owner]
    whole = _gauss(func, owner, lo, hi)
    accepted = np.zeros(n_owners)
    rounding = 64 * np.finfo(float).eps
    while True:
        mid = 0.5 * (lo + hi)
        left, right = _gauss(func, owner, lo, mid), _gauss(func, owner, mid, hi)
        halves = left + right
        scale = np.abs(accepted + np.bincount(owner, weights=halves, minlength=n_owners))
        scale = np.where(scale > 0, scale, 1.0)[owner]
        error = np.abs(halves - whole)
        done = ((error <= rtol * scale * (hi - lo) / span)
                | (error <= rounding * (np.abs(left) + np.abs(right)))
                | (mid <= lo) | (mid >= hi))
        if 2 * np.count_nonzero(~done) > max_panels:
            done[:] = True                  # tolerance out of reach: keep the best estimate
        accepted += np.bincount(owner[done], weights=halves[done], minlength=n_owners)
        if done.all():
            return accepted
        keep = ~done
        lo, mid, hi, owner, span = lo[keep], mid[keep], hi[keep], owner[keep], span[keep]
        whole = np.concatenate([left[keep], right[keep]])
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
        owner, span = np.concatenate([owner, owner]), np.concatenate([span, span])


CLOSED_FORM_ORDERS = (0, 2)
"""Moment orders integrated in closed form on flat PSD segments (`_closed_form_moments`)."""

_EVALUATION_BLOCK = 1 << 21
"""Most (panel, node, mode) terms evaluated at once [-], to bound memory."""


def _gauss(func, owner: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """10-point Gauss-Legendre integral of each panel's function on [lo, hi]."""
    half = 0.5 * (hi - lo)
    points = (0.5 * (hi + lo))[:, None] + half[:, None] * _GAUSS_NODES
    values = np.empty(points.shape)
    step = max(1, _EVALUATION_BLOCK // (points.shape[1] * 64))
    for start in range(0, len(points), step):
        block = slice(start, start + step)
        values[block] = func(owner[block], points[block])
    return half * (values @ _GAUSS_WEIGHTS)


_RESONANCE_MARKS = np.array([-8.0, -2.0, -0.5, 0.0, 0.5, 2.0, 8.0])
"""Panel edges around each resonance, in half-power half-widths zeta f_j [-]."""


def _resonance_panels(freq_hz: np.ndarray, zeta: np.ndarray, f_lo: float, f_hi: float):
    """Initial panels over [f_lo, f_hi] for each row: edges at and around every resonance."""
    marks = (freq_hz[..., None] * (1 + zeta[..., None] * _RESONANCE_MARKS))
    marks = marks.reshape(len(freq_hz), -1)
    ends = np.broadcast_to([f_lo, f_hi], (len(freq_hz), 2))
    edges = np.sort(np.clip(np.concatenate([ends, marks], axis=1), f_lo, f_hi), axis=1)
    lo, hi = edges[:, :-1], edges[:, 1:]
    keep = hi > lo
    owner = np.broadcast_to(np.arange(len(freq_hz))[:, None], lo.shape)
    return lo[keep], hi[keep], owner[keep]
