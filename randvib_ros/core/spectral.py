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
from functools import cached_property

import numpy as np

from randvib_ros.core.compiled import kernel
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
        f = _frequencies(freq_hz)
        return _evaluate_rows(*self.rows, f).reshape(self.constant.shape + f.shape)

    def power(self, freq_hz) -> np.ndarray:
        """|H|^2 at `freq_hz` (n,) [Hz]: shape (..., n) float, without the complex values."""
        f = _frequencies(freq_hz)
        return power_rows(*self.rows, f).reshape(self.constant.shape + f.shape)

    @cached_property
    def rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        The batch flattened for the compiled loops, formed once per transfer.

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

    def pole_residue(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Partial fractions H(f) = h + sum_k [r_k / (f - p_k) - conj(r_k) / (f + conj(p_k))].

        Returns (h, p, r). Each mode contributes the pole p = f_j (sqrt(1 - zeta^2) + i zeta)
        and its mirror image -conj(p), both in the upper half plane, so that no pole of H or
        of conj(H) lies on the real axis; the mirror's residue -conj(r) follows from
        H(-f) = conj(H(f)). When the whole batch shares its modes the poles come once, shape
        (J,), for every row's residues.
        """
        constant, numerators, fj, zeta = self.rows
        c_sum, poles, residues = _partial_fraction_rows(numerators, fj, zeta)
        batch, j = self.constant.shape, numerators.shape[1]
        return ((constant - c_sum).reshape(batch),
                poles[0] if len(poles) == 1 else poles.reshape(batch + (j,)),
                residues.reshape(batch + (j,)))


def squared_magnitude(values: np.ndarray) -> np.ndarray:
    """|values|^2 of a complex array, without the square root of `np.abs`."""
    return values.real**2 + values.imag**2


def response_psd(transfer, grid: np.ndarray, input_psd: np.ndarray) -> np.ndarray:
    """
    PSD of a response on `grid` [Hz] under `input_psd` there, summed over the inputs.

    `transfer` is any transfer with `power(freq_hz)` (batch ..., n_inputs); the sum runs
    over its last batch axis, the uncorrelated inputs, and the result has the units of
    `input_psd` times |H|^2.
    """
    return transfer.power(grid).sum(axis=-2) * input_psd


def _closed_form_moments(transfer: ModalTransfer, f_lo, f_hi, weight, orders
                         ) -> list[np.ndarray]:
    """
    Sum over segments k of weight_k x int f^order |H|^2 df over [f_lo_k, f_hi_k] [Hz].

    One compiled call (`moment_rows`) forms the partial fractions and the Cauchy sums once
    for all the segments and orders, and the logarithms once per segment for the whole batch
    when its poles are shared.

    Notes
    -----
    With H = h + sum_k r_k / (f - p_k) and L_k = log((f_hi - p_k) / (f_lo - p_k)),

        int |H|^2 df = |h|^2 (f_hi - f_lo) + 2 Re(conj(h) sum_k r_k L_k)
                       + Re sum_k sum_m r_k conj(r_m) (L_k - conj(L_m)) / (p_k - conj(p_m)),

    and the double sum equals 2 Re sum_k r_k L_k conj(s(conj p_k)), s(z) = sum_m r_m / (z - p_m);
    f - p_k stays in the lower half plane along the real axis, so the principal logarithm
    is continuous over the band. For order 2, f H = h f + G(f) with G = sum_k r_k +
    sum_k r_k p_k / (f - p_k), since f / (f - p) = 1 + p / (f - p); so int f^2 |H|^2 =
    |h|^2 (f_hi^3 - f_lo^3) / 3 + 2 Re(conj(h) int f G) + int |G|^2.

    A partial-fraction sum h + sum_k [r_k / (f - p_k) + sign conj(r_k) / (f + conj p_k)] has
    s(conj p_k) = sum_m A_km r_m + sign B_km conj(r_m), with A_km = 1 / (conj p_k - p_m) and
    B_km = 1 / (conj p_k + conj p_m), and s(-p_k) = -sign conj(s(conj p_k)); so the double
    sum needs two J x J Cauchy matrices, not one 2J x 2J. H has sign = -1
    (H(-f) = conj H(f)); G has residues r p and sign +1.

    """
    moments = moment_rows(*transfer.rows, np.asarray(f_lo, float), np.asarray(f_hi, float),
                           np.asarray(weight, float), 0 in orders, 2 in orders)
    batch = transfer.numerators.shape[:-2]
    return [moments[0 if order == 0 else 1].reshape(batch) for order in orders]


@kernel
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


def _frequencies(freq_hz) -> np.ndarray:
    """Frequencies [Hz] as the compiled loops take them: contiguous, 1-D, float."""
    return np.ascontiguousarray(np.atleast_1d(np.asarray(freq_hz, dtype=float)))


@kernel
def _evaluate_parts(constant, numerators, fj, zeta, f):
    """
    Real and imaginary parts (R, n) of H of each row at each f [Hz].

    constant (R,), numerators (R, J, 3), f_j and zeta (1 or R, J); a single row of f_j and
    zeta is shared by every row of numerators, and its mode factors 1 / D_j(f) are then
    formed once. Each power of f is summed over the modes, then applied; vanishing
    coefficients are skipped, so real ones ('modal' has only real c_j) cost real arithmetic.
    The innermost loops run along f, which the compiler vectorises.
    """
    rows, modes, n = numerators.shape[0], numerators.shape[1], len(f)
    shared = fj.shape[0] == 1
    inverse_re = np.empty((modes, n))
    inverse_im = np.empty((modes, n))
    re = np.empty((rows, n))
    im = np.empty((rows, n))
    sum_re = np.empty(n)
    sum_im = np.empty(n)
    for r in range(rows):
        if r == 0 or not shared:
            q = 0 if shared else r
            for k in range(modes):               # 1 / (a + i b) = (a - i b) / (a^2 + b^2)
                square, damping = fj[q, k] * fj[q, k], 2.0 * zeta[q, k] * fj[q, k]
                for i in range(n):
                    a = square - f[i] * f[i]
                    b = damping * f[i]
                    scale = 1.0 / (a * a + b * b)
                    inverse_re[k, i] = a * scale
                    inverse_im[k, i] = -b * scale
        re[r, :] = constant[r].real
        im[r, :] = constant[r].imag
        for p in range(3):
            used = False
            sum_re[:] = 0.0
            sum_im[:] = 0.0
            for k in range(modes):
                c = numerators[r, k, p]
                if c.real != 0.0:
                    used = True
                    for i in range(n):
                        sum_re[i] += c.real * inverse_re[k, i]
                        sum_im[i] += c.real * inverse_im[k, i]
                if c.imag != 0.0:
                    used = True
                    for i in range(n):
                        sum_re[i] -= c.imag * inverse_im[k, i]
                        sum_im[i] += c.imag * inverse_re[k, i]
            if used:
                for i in range(n):
                    power = 1.0 if p == 0 else (f[i] if p == 1 else f[i] * f[i])
                    re[r, i] += sum_re[i] * power
                    im[r, i] += sum_im[i] * power
    return re, im


@kernel
def _evaluate_rows(constant, numerators, fj, zeta, f):
    """H of each row at each f [Hz] (R, n) complex; arguments as `_evaluate_parts`."""
    re, im = _evaluate_parts(constant, numerators, fj, zeta, f)
    out = np.empty(re.shape, np.complex128)
    for r in range(re.shape[0]):
        for i in range(re.shape[1]):
            out[r, i] = complex(re[r, i], im[r, i])
    return out


@kernel
def power_rows(constant, numerators, fj, zeta, f):
    """|H|^2 of each row at each f [Hz] (R, n); arguments as `_evaluate_parts`."""
    re, im = _evaluate_parts(constant, numerators, fj, zeta, f)
    return re * re + im * im


@kernel
def _reciprocal(z):
    """1 / z as conj(z) / |z|^2: one real division (both poles' sums lie off the real axis)."""
    scale = 1.0 / (z.real * z.real + z.imag * z.imag)
    return complex(z.real * scale, -z.imag * scale)


@kernel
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


@kernel
def moment_rows(constant, numerators, fj, zeta, f_lo, f_hi, weight, order_0, order_2):
    """
    Weighted sums over segments of the moments of order 0 and 2 (result rows 0 and 1).

    constant, numerators, f_j and zeta as `_evaluate_parts`; segment s spans
    [f_lo[s], f_hi[s]] [Hz] with weight[s].
    """
    c_sum, poles, residues = _partial_fraction_rows(numerators, fj, zeta)
    rows, modes = residues.shape
    segments = len(f_lo)
    shared = poles.shape[0] == 1
    out = np.zeros((2, rows))
    logs = np.empty((segments, modes), np.complex128)
    mirror_logs = np.empty((segments, modes), np.complex128)
    cauchy = np.empty((modes, modes), np.complex128)              # A_km
    mirror_cauchy = np.empty((modes, modes), np.complex128)       # B_km
    weighted = np.empty(modes, np.complex128)
    s_0 = np.empty(modes, np.complex128)
    s_2 = np.empty(modes, np.complex128)
    for r in range(rows):
        q = 0 if shared else r
        if r == 0 or not shared:
            for s in range(segments):
                for k in range(modes):
                    p = poles[q, k]
                    logs[s, k] = np.log((f_hi[s] - p) / (f_lo[s] - p))
                    mirror_logs[s, k] = np.log((f_hi[s] + p.conjugate())
                                               / (f_lo[s] + p.conjugate()))
            for k in range(modes):
                pk = poles[q, k].conjugate()
                for m in range(modes):
                    cauchy[k, m] = _reciprocal(pk - poles[q, m])
                    mirror_cauchy[k, m] = _reciprocal(pk + poles[q, m].conjugate())
        res = residues[r]
        c = 0j
        for k in range(modes):
            weighted[k] = res[k] * poles[q, k]
            c += res[k] - res[k].conjugate()
        for k in range(modes):
            acc_0 = 0j
            acc_2 = 0j
            for m in range(modes):
                a, b = cauchy[k, m], mirror_cauchy[k, m]
                acc_0 += a * res[m] - b * res[m].conjugate()                # sign -1
                if order_2:
                    acc_2 += a * weighted[m] + b * weighted[m].conjugate()  # sign +1
            s_0[k] = acc_0
            s_2[k] = acc_2
        h = constant[r] - c_sum[r]
        for s in range(segments):
            lo, hi = f_lo[s], f_hi[s]
            width = hi - lo
            if order_0:
                out[0, r] += weight[s] * _mirrored_abs2(h, res, -1.0, s_0, logs[s],
                                                        mirror_logs[s], width)
            if order_2:
                f_g = c * (hi * hi - lo * lo) / 2.0
                for k in range(modes):
                    p = poles[q, k]
                    f_g += (weighted[k] * (width + p * logs[s, k])
                            + weighted[k].conjugate() * (width - p.conjugate()
                                                         * mirror_logs[s, k]))
                out[1, r] += weight[s] * (
                    (h.real * h.real + h.imag * h.imag) * (hi**3 - lo**3) / 3.0
                    + 2.0 * (h.conjugate() * f_g).real
                    + _mirrored_abs2(c, weighted, 1.0, s_2, logs[s], mirror_logs[s], width))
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
    closed = [row for row, order in enumerate(orders) if order in CLOSED_FORM_ORDERS]
    flat_lo, flat_hi, flat_level = psd.flat_segments
    if closed and len(flat_lo):
        exact = _closed_form_moments(transfer, flat_lo, flat_hi, flat_level,
                                     [orders[row] for row in closed])
        for row, value in zip(closed, exact):
            totals[row] += value
    for f_lo, f_hi, level, exponent in psd.segments:
        wanted = [row for row, order in enumerate(orders)
                  if not (exponent == 0.0 and row in closed)]
        if wanted:
            values = quadrature_rows(*transfer.rows, f_lo, f_hi, level, exponent,
                                     np.array([orders[row] for row in wanted]),
                                     QUADRATURE_RTOL, MAX_PANELS)
            for row, value in zip(wanted, values):
                totals[row] += value.reshape(batch_shape)
    return totals


MAX_PANELS = 100000
"""Most panels one row's quadrature refines on a segment, which bounds its time [-]."""

RESONANCE_MARKS = np.array([-8.0, -2.0, -0.5, 0.0, 0.5, 2.0, 8.0])
"""First panel edges around each resonance, in half-power half-widths zeta f_j [-]."""

_ROUNDING = 64 * float(np.finfo(float).eps)
"""Smallest difference between a panel's two estimates that is not rounding, relative [-]."""

_STACK_DEPTH = 64
"""Bisection levels a panel can go through before its ends meet in double precision [-]."""


@kernel
def quadrature_rows(constant, numerators, fj, zeta, f_lo, f_hi, level, exponent, orders, rtol,
                    max_panels):
    """
    Int f^order |H|^2 S(f) df over one PSD segment for each row and order (n_orders, R).

    S(f) = level (f / f_lo)^exponent on [f_lo, f_hi] [Hz]; rows as `_evaluate_parts`;
    orders (n_orders,) int. Each row starts from panels with edges at and around every
    resonance (`RESONANCE_MARKS`); a panel is integrated by 10-point Gauss-Legendre whole
    and in two halves, and bisected (depth first) until the two differ by at most its share
    of `rtol` of the row's first estimate, or by what rounding can resolve; the halves' sum is
    kept, so the error is well below the tolerance. No power law times a rational function
    has an elementary integral, hence the quadrature here and the closed form on flat
    segments.
    """
    rows, modes = numerators.shape[0], numerators.shape[1]
    n_orders = len(orders)
    shared = fj.shape[0] == 1
    out = np.zeros((n_orders, rows))
    marks = len(RESONANCE_MARKS)
    edges = np.empty(2 + modes * marks)
    capacity = len(edges) + _STACK_DEPTH
    stack_lo, stack_hi = np.empty(capacity), np.empty(capacity)
    stack_whole = np.empty((capacity, n_orders))
    left, right = np.empty(n_orders), np.empty(n_orders)
    estimate = np.empty(n_orders)
    span = f_hi - f_lo
    for r in range(rows):
        q = 0 if shared else r
        edges[0], edges[1] = f_lo, f_hi
        for k in range(modes):
            for m in range(marks):
                mark = fj[q, k] * (1.0 + zeta[q, k] * RESONANCE_MARKS[m])
                edges[2 + k * marks + m] = min(max(mark, f_lo), f_hi)
        ordered = np.sort(edges)
        count = 0
        estimate[:] = 0.0
        for e in range(len(ordered) - 1):
            if ordered[e + 1] > ordered[e]:
                stack_lo[count], stack_hi[count] = ordered[e], ordered[e + 1]
                _gauss_panel(constant, numerators, fj, zeta, r, q, ordered[e], ordered[e + 1],
                             f_lo, level, exponent, orders, stack_whole[count])
                estimate += stack_whole[count]
                count += 1
        for o in range(n_orders):
            estimate[o] = abs(estimate[o]) if estimate[o] != 0.0 else 1.0
        refined = 0
        while count > 0:
            count -= 1
            lo, hi = stack_lo[count], stack_hi[count]
            mid = 0.5 * (lo + hi)
            _gauss_panel(constant, numerators, fj, zeta, r, q, lo, mid, f_lo, level, exponent,
                         orders, left)
            _gauss_panel(constant, numerators, fj, zeta, r, q, mid, hi, f_lo, level, exponent,
                         orders, right)
            done = mid <= lo or mid >= hi or refined >= max_panels or count + 2 > capacity
            if not done:
                done = True
                for o in range(n_orders):
                    error = abs(left[o] + right[o] - stack_whole[count, o])
                    if (error > rtol * estimate[o] * (hi - lo) / span
                            and error > _ROUNDING * (abs(left[o]) + abs(right[o]))):
                        done = False
            refined += 1
            if done:
                for o in range(n_orders):
                    out[o, r] += left[o] + right[o]
            else:
                stack_lo[count], stack_hi[count] = lo, mid
                stack_whole[count] = left
                stack_lo[count + 1], stack_hi[count + 1] = mid, hi
                stack_whole[count + 1] = right
                count += 2
    return out


@kernel
def _gauss_panel(constant, numerators, fj, zeta, r, q, lo, hi, f_ref, level, exponent, orders,
                 out):
    """10-point Gauss-Legendre integrals over [lo, hi] of f^order |H_r|^2 S into `out`."""
    half, centre = 0.5 * (hi - lo), 0.5 * (hi + lo)
    points = centre + half * _GAUSS_NODES
    power = power_rows(constant[r:r + 1], numerators[r:r + 1], fj[q:q + 1], zeta[q:q + 1],
                       points)[0]
    out[:] = 0.0
    for g in range(len(points)):
        f = points[g]
        value = half * _GAUSS_WEIGHTS[g] * power[g] * level * (f / f_ref) ** exponent
        for o in range(len(orders)):
            out[o] += value * f ** orders[o]


def integrate_adaptive(func, edges: np.ndarray, rtol: float = QUADRATURE_RTOL) -> float:
    """
    Int func(f) df over consecutive panels `edges` (n,) [Hz], for any vectorised smooth func.

    The references and estimates integrate functions other than rows of modal transfers
    (which `quadrature_rows` compiles); this is the same rule (`RESONANCE_MARKS` edges given
    by the caller, 10-point Gauss-Legendre, bisection to `rtol` or rounding, `MAX_PANELS`)
    on numpy arrays of panels.
    """
    edges = np.asarray(edges, float)
    lo, hi = edges[:-1], edges[1:]
    def by_rows(rows, f):
        return func(f.ravel()).reshape(f.shape)

    return float(integrate_panels(by_rows, lo, hi, np.zeros(len(lo), int), 1, rtol)[0])


def integrate_panels(func, lo: np.ndarray, hi: np.ndarray, owner: np.ndarray, n_owners: int,
                     rtol: float = QUADRATURE_RTOL, max_panels: int = MAX_PANELS) -> np.ndarray:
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
    while True:
        mid = 0.5 * (lo + hi)
        left, right = _gauss(func, owner, lo, mid), _gauss(func, owner, mid, hi)
        halves = left + right
        scale = np.abs(accepted + np.bincount(owner, weights=halves, minlength=n_owners))
        scale = np.where(scale > 0, scale, 1.0)[owner]
        error = np.abs(halves - whole)
        done = ((error <= rtol * scale * (hi - lo) / span)
                | (error <= _ROUNDING * (np.abs(left) + np.abs(right)))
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
