"""Exact mean square of modal transfer functions against quadrature and closed forms."""

from hypothesis import given, seed, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from randvib_ros.core.psd import PsdSpec, psd_from_g2
from randvib_ros.core.spectral import (
    MAX_PANELS,
    QUADRATURE_RTOL,
    ModalTransfer,
    integrate_adaptive,
    moment_rows,
    quadrature_rows,
    spectral_moment,
    spectral_moments,
)


def integral_abs2(transfer, f_lo, f_hi, order=0):
    """int f^order |H|^2 df over [f_lo, f_hi] [Hz]: the closed form on a flat unit PSD."""
    return spectral_moments(transfer, PsdSpec(np.array([f_lo, f_hi]), np.ones(2)), (order,))[0]


def sdof_transmissibility(fn, zeta):
    return ModalTransfer(np.array(0j), np.array([[fn**2, 2j * zeta * fn, 0]]), np.array([fn]),
                         np.array([zeta]))


def real_system(numerators):
    """Numerators (..., 3) of a real system: a and c real, b imaginary (H(-f) = conj H(f))."""
    return numerators * np.array([1, 1j, 1])


def draw_transfer(data, n_modes, zeta, freq_range, magnitude):
    """A random real system's transfer: n_modes in freq_range [Hz], coefficients <= magnitude."""
    values = st.floats(-magnitude, magnitude, allow_nan=False)
    freq = np.sort(np.array(data.draw(st.lists(st.floats(*freq_range), min_size=n_modes,
                                               max_size=n_modes))))
    coeffs = np.array(data.draw(st.lists(values, min_size=3 * n_modes, max_size=3 * n_modes)))
    numerators = coeffs.reshape(n_modes, 3) * np.array([freq**2, freq, np.ones(n_modes)]).T
    return ModalTransfer(np.array(complex(data.draw(values))), real_system(numerators), freq,
                         np.full(n_modes, zeta))


def resonance_edges(transfer, f_lo, f_hi):
    """Quadrature panel edges [Hz] at each resonance and its half-power points."""
    freq, zeta = transfer.freq_hz, transfer.zeta
    edges = np.unique(np.r_[f_lo, f_hi, freq * (1 - zeta), freq, freq * (1 + zeta)])
    return edges[(edges >= f_lo) & (edges <= f_hi)]


def test_white_noise_sdof_closed_form():
    # int_0^inf |T|^2 df = pi f_n (1 + 4 zeta^2) / (4 zeta); the tail above 1e7 f_n is
    # 4 zeta^2 f_n^2 / f_hi, and the part below 1e-9 f_n about 1e-9 f_n: below 1e-9 relative.
    fn, zeta = 100.0, 0.05
    exact = np.pi * fn * (1 + 4 * zeta**2) / (4 * zeta)
    got = integral_abs2(sdof_transmissibility(fn, zeta), 1e-9 * fn, 1e7 * fn)
    assert got == pytest.approx(exact, rel=1e-8)


def test_pole_residue_form_equals_modal_form():
    rng = np.random.default_rng(1)
    transfer = ModalTransfer(np.array(0.3 + 0j), real_system(rng.normal(size=(5, 3))),
                             np.sort(rng.uniform(10, 400, 5)), rng.uniform(0.01, 0.2, 5))
    h, poles, residues = transfer.pole_residue()
    f = np.linspace(1, 800, 97)[:, None]
    values = h + (residues / (f - poles) - residues.conj() / (f + poles.conj())).sum(axis=1)
    np.testing.assert_allclose(values, transfer(f[:, 0]), rtol=1e-11)


@seed(20261213)
@settings(max_examples=60, deadline=None)
@given(n_modes=st.integers(1, 6), zeta=st.floats(0.005, 0.3), data=st.data())
def test_closed_form_matches_adaptive_quadrature(n_modes, zeta, data):
    transfer = draw_transfer(data, n_modes, zeta, (2.0, 900.0), 10.0)
    f_lo, f_hi = 1.0, 1000.0
    edges = resonance_edges(transfer, f_lo, f_hi)
    numeric = integrate_adaptive(lambda f: np.abs(transfer(f)) ** 2, edges, rtol=1e-12)
    assert integral_abs2(transfer, f_lo, f_hi) == pytest.approx(numeric, rel=1e-8, abs=1e-9)


def test_nearly_coincident_poles_stay_accurate():
    # A light component tuned to a mode gives two close poles with large, opposite residues.
    split = 1e-4
    transfer = ModalTransfer(np.array(0j), np.array([[0, 0, 1e3], [0, 0, -1e3]]) + 0j,
                             np.array([100.0, 100.0 * (1 + split)]), np.array([0.05, 0.05]))
    numeric = integrate_adaptive(lambda f: np.abs(transfer(f)) ** 2,
                                 np.array([1.0, 90, 100, 110, 500]), rtol=1e-13)
    assert integral_abs2(transfer, 1.0, 500.0) == pytest.approx(numeric, rel=1e-7)


def test_sloped_segments_use_quadrature_and_agree_with_a_fine_grid():
    psd = psd_from_g2([20, 50, 800, 2000], [0.026, 0.16, 0.16, 0.026])
    transfer = sdof_transmissibility(300.0, 0.05)
    f = np.geomspace(20, 2000, 400001)
    grid = np.trapezoid(np.abs(transfer(f)) ** 2 * psd(f), f)
    assert spectral_moment(transfer, psd) == pytest.approx(grid, rel=1e-7)
    # Second moment: the zero-crossing rate of a narrow-band response is near f_n.
    rate = np.sqrt(spectral_moment(transfer, psd, 2) / spectral_moment(transfer, psd))
    assert 250 < rate < 500


def test_batched_transfers_integrate_element_wise():
    a = sdof_transmissibility(100.0, 0.05)
    b = sdof_transmissibility(200.0, 0.02)
    batch = ModalTransfer(np.array([0j, 0j]), np.stack([a.numerators, b.numerators]),
                          np.stack([a.freq_hz, b.freq_hz]), np.stack([a.zeta, b.zeta]))
    np.testing.assert_allclose(integral_abs2(batch, 1, 500),
                               [integral_abs2(a, 1, 500), integral_abs2(b, 1, 500)], rtol=1e-14)


@seed(11)
@settings(max_examples=40, deadline=None)
@given(n_modes=st.integers(1, 5), zeta=st.floats(0.01, 0.3), data=st.data())
def test_second_moment_closed_form_matches_quadrature(n_modes, zeta, data):
    transfer = draw_transfer(data, n_modes, zeta, (5.0, 400.0), 5.0)
    edges = resonance_edges(transfer, 1.0, 500.0)
    numeric = integrate_adaptive(lambda f: f**2 * np.abs(transfer(f)) ** 2, edges, rtol=1e-12)
    assert integral_abs2(transfer, 1.0, 500.0, order=2) == pytest.approx(numeric, rel=1e-8,
                                                                         abs=1e-6)


def test_batch_sharing_its_modes_equals_the_term_by_term_sum():
    rng = np.random.default_rng(7)
    n_modes = 6
    fj, zeta = np.sort(rng.uniform(10, 400, n_modes)), rng.uniform(0.01, 0.2, n_modes)
    shape = (2, 2, n_modes)
    pair = ModalTransfer(rng.normal(size=shape[:2]) + 0j,
                         real_system(rng.normal(size=shape + (3,))),
                         np.broadcast_to(fj, shape), np.broadcast_to(zeta, shape))
    parts = list(pair)
    assert len(parts) == 2 and pair.shared_modes() is not None
    def by_terms(part, f):
        a, b, c = (part.numerators[..., m, None] for m in range(3))
        return part.constant[:, None] + ((a + b * f + c * f**2) / (
            fj[:, None]**2 - f**2 + 2j * zeta[:, None] * fj[:, None] * f)).sum(axis=-2)

    edges = np.unique(np.r_[1.0, 800.0, (fj * (1 + np.outer([-2, 0, 2], zeta))).ravel()])
    for k, part in enumerate(parts):
        np.testing.assert_allclose(pair(np.linspace(1, 800, 97))[k],
                                   by_terms(part, np.linspace(1, 800, 97)), rtol=1e-12)
        for row in range(2):
            numeric = integrate_adaptive(lambda f, h=part, r=row: np.abs(by_terms(h, f)[r])**2,
                                         edges[(edges >= 1) & (edges <= 800)], rtol=1e-12)
            assert integral_abs2(pair, 1.0, 800.0)[k, row] == pytest.approx(numeric, rel=1e-9)


@seed(20261217)
@settings(max_examples=40, deadline=None)
@given(n_modes=st.integers(1, 6), zeta=st.floats(0.005, 0.3), data=st.data())
def test_quadrature_of_a_flat_segment_equals_the_closed_form(n_modes, zeta, data):
    # The quadrature (for sloped segments) run on a flat one, against the closed form.
    transfer = draw_transfer(data, n_modes, zeta, (5.0, 900.0), 10.0)
    f_lo, f_hi, level = 3.0, 1200.0, 0.7
    numeric = quadrature_rows(*transfer.rows, f_lo, f_hi, level, 0.0, np.array([0, 2]),
                              QUADRATURE_RTOL, MAX_PANELS)
    exact = moment_rows(*transfer.rows, np.array([f_lo]), np.array([f_hi]), np.array([level]),
                        True, True)
    np.testing.assert_allclose(numeric, exact, rtol=1e-9, atol=1e-9 * np.abs(exact).max())


@seed(20261218)
@settings(max_examples=25, deadline=None)
@given(n_modes=st.integers(1, 5), zeta=st.floats(0.01, 0.3), slope=st.floats(0.5, 6.0),
       sign=st.sampled_from([-1.0, 1.0]), data=st.data())
def test_quadrature_of_a_sloped_segment_equals_numpy_quadrature(n_modes, zeta, slope, sign,
                                                                data):
    # A power law of `slope` dB/octave times |H|^2, against the package's numpy quadrature
    # (the direct-FRF reference's) of the transfer evaluated by its own loop.
    transfer = draw_transfer(data, n_modes, zeta, (30.0, 700.0), 5.0)
    psd = psd_from_g2([20.0, 1000.0], [0.04, 0.04 * 50.0 ** (sign * slope / 3.0103)])
    assert not psd.is_flat
    for order in (0, 2):
        numeric = integrate_adaptive(lambda f, k=order: f**k * np.abs(transfer(f)) ** 2 * psd(f),
                                     resonance_edges(transfer, 20.0, 1000.0), rtol=1e-12)
        assert spectral_moment(transfer, psd, order) == pytest.approx(numeric, rel=1e-8)
