"""Design answers: mass-acceleration curve, ranking, tuning, test specification."""

import numpy as np
import pytest

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.design import (
    envelope_spec,
    mass_acceleration_curve,
    rank_mountings,
    tune_connection,
)
from randvib_ros.core.errors import InputError
from randvib_ros.core.units import accel_to_g
from randvib_ros.validation import CASE_A_MODE_3


@pytest.fixture(scope='module')
def case_a_curve(truss, paper_psd):
    return mass_acceleration_curve(truss, paper_psd, mu=[1e-6, 1e-4, 1e-3, 1e-2, 0.1],
                                   node_id=8, direction='x')


def test_case_a_envelope_tends_to_the_light_component_asymptote(case_a_curve):
    papers = 7.2 * CASE_A_MODE_3['sigma_yc_g']                      # 61.9 g
    assert accel_to_g(case_a_curve.sigma[0]) == pytest.approx(papers, rel=0.02)
    asymptote = case_a_curve.asymptote
    assert asymptote.mode_number == 3
    assert accel_to_g(asymptote.mount_rms) == pytest.approx(8.59, abs=0.01)
    assert accel_to_g(asymptote.component_rms) == pytest.approx(61.7, abs=0.05)
    # The decoupled limit lies within 0.5 % of the single-mode asymptote.
    assert case_a_curve.limit_sigma == pytest.approx(asymptote.component_rms, rel=5e-3)
    assert case_a_curve.limit_fc_hz == pytest.approx(144.46 * 1.004, rel=2e-3)


def test_envelope_decreases_with_mass_and_stays_below_miles(case_a_curve):
    assert np.all(np.diff(case_a_curve.sigma) < 0)
    assert np.all(case_a_curve.sigma < case_a_curve.miles_sigma)
    np.testing.assert_allclose(case_a_curve.fc_hz, 145.3, rtol=0.01)   # tuned to mode 3


def test_node_8_is_the_most_critical_mounting(truss, paper_psd):
    rows = rank_mountings(truss, paper_psd, mu=1e-3)
    assert len(rows) == 24
    assert (rows[0].node_id, rows[0].direction) == (8, 'x')
    assert [r.sigma for r in rows] == sorted((r.sigma for r in rows), reverse=True)
    along = {(r.node_id, r.direction): r.sigma for r in rows}
    # Cases C and F: the component across the excitation is low.
    across = {(r.node_id, r.direction): r.sigma
              for r in rank_mountings(truss, paper_psd, mu=1e-3, excitation='y')}
    for node in (8, 11):
        assert across[(node, 'x')] < 0.3 * along[(node, 'x')]


def test_tuning_finds_the_quietest_stiffness_and_the_band_to_avoid(truss, paper_psd):
    tuning = tune_connection(truss, paper_psd, fc_bounds_hz=(60.0, 400.0), mu=0.01, node_id=8,
                             direction='x', allowable=20 * 9.80665)
    assert 60 <= tuning.best_fc_hz <= 400
    assert tuning.best_sigma <= tuning.sigma.min() * (1 + 1e-9)
    assert tuning.best_stiffness == pytest.approx(
        0.01 * truss.total_mass * (2 * np.pi * tuning.best_fc_hz) ** 2)
    (lo, hi), = tuning.avoid_hz
    assert lo < 144.4 < hi
    for fc in (lo * 0.97, hi * 1.03):
        assert evaluate_component(truss, paper_psd, node_id=8, direction='x', mass_ratio=0.01,
                                  hard_mounted_frequency_hz=fc).sigma < tuning.allowable
    with pytest.raises(InputError, match=r'allowable must be finite and positive'):
        tune_connection(truss, paper_psd, fc_bounds_hz=(60.0, 400.0), mu=0.01, node_id=8,
                        direction='x', allowable=-1.0)


def test_test_spec_envelopes_the_interface_psd(truss, paper_psd):
    load = evaluate_component(truss, paper_psd, node_id=8, direction='x', mass_ratio=0.01,
                              hard_mounted_frequency_hz=144.4)
    for count in (3, 6, 10):
        spec = envelope_spec(load.freq_hz, load.interface_psd, count)
        assert len(spec.freq_hz) <= count
        assert spec.band_hz == (load.freq_hz[0], load.freq_hz[-1])
        assert np.all(spec(load.freq_hz) >= load.interface_psd * (1 - 1e-12))
    fewer = envelope_spec(load.freq_hz, load.interface_psd, 3)
    more = envelope_spec(load.freq_hz, load.interface_psd, 10)
    assert load.interface_sigma < more.rms() <= fewer.rms()
    with pytest.raises(InputError, match='breakpoints must be at least 2, got 1'):
        envelope_spec(load.freq_hz, load.interface_psd, 1)


def test_interface_force(truss, paper_psd):
    load = evaluate_component(truss, paper_psd, node_id=8, direction='x', mass_ratio=0.01,
                              hard_mounted_frequency_hz=144.4)
    mass = load.case.component_mass
    assert load.interface_force_rms == pytest.approx(mass * load.sigma)
    f = load.freq_hz
    force_ms = np.sum(0.5 * (load.interface_force_psd[1:] + load.interface_force_psd[:-1])
                      * np.diff(f))
    assert np.sqrt(force_ms) == pytest.approx(load.interface_force_rms, rel=0.01)
