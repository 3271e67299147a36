"""Closed-form estimates: Miles on a flat spectrum, the tuned two-DOF amplification."""

import numpy as np
import pytest

from randvib_ros.core.estimates import (
    expected_peak_factor,
    miles_rms,
    sdof_transmissibility,
    tuned_amplification,
)
from randvib_ros.core.psd import psd_from_g2
from randvib_ros.core.spectral import ModalTransfer, spectral_moment
from randvib_ros.core.units import accel_to_g


def test_miles_on_a_flat_spectrum_is_the_exact_sdof_rms_to_first_order():
    # Exact: int_0^inf |T|^2 df = pi f_n Q/2 (1 + 4 zeta^2); Miles drops the (1 + 4 zeta^2).
    fn, zeta, level = 200.0, 0.05, 0.04
    psd = psd_from_g2([1e-3, 2e6], [level, level])
    sdof = ModalTransfer(np.array(0j), np.array([[fn**2, 2j * zeta * fn, 0]]), np.array([fn]),
                         np.array([zeta]))
    exact = accel_to_g(np.sqrt(spectral_moment(sdof, psd)))
    miles = miles_rms(fn, level, 1 / (2 * zeta))
    assert exact / miles == pytest.approx(np.sqrt(1 + 4 * zeta**2), rel=1e-5)
    assert miles == pytest.approx(np.sqrt(np.pi / 2 * 200 * 0.04 * 10))


def test_transmissibility_at_resonance_is_about_q():
    t = sdof_transmissibility([100.0], 100.0, 0.05)
    assert abs(t[0]) == pytest.approx(np.sqrt(1 + 1 / (4 * 0.05**2)), rel=1e-12)


def test_tuned_amplification_is_the_papers_7_2():
    q_eff, tuning = tuned_amplification(0.05)
    assert q_eff == pytest.approx(7.2, abs=0.03)
    assert tuning == pytest.approx(1.0, abs=0.01)
    lighter_damping, _ = tuned_amplification(0.02)
    assert lighter_damping > q_eff


def test_peak_factor_closed_form():
    rate, duration = 150.0, 120.0
    root = np.sqrt(2 * np.log(rate * duration))
    assert expected_peak_factor(rate, duration) == pytest.approx(root + 0.5772156649 / root)
    assert expected_peak_factor(0.001, 1.0) == 1.0       # fewer than e cycles: no extreme
