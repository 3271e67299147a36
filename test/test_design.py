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
from randvib_ros.core.placement import PlacementSpec
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.units import accel_to_g
from randvib_ros.validation import CASE_A_MODE_3


@pytest.fixture(scope='module')
def case_a_curve(truss, paper_psd):
    return mass_acceleration_curve(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                                   mu=[1e-6, 1e-4, 1e-3, 1e-2, 0.1])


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
    tuning = tune_connection(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                             fc_bounds_hz=(60.0, 400.0), mu=0.01, allowable=20 * 9.80665)
    assert 60 <= tuning.best_fc_hz <= 400
    assert tuning.best_sigma <= tuning.sigma.min() * (1 + 1e-9)
    assert tuning.best_stiffness == pytest.approx(
        0.01 * truss.total_mass * (2 * np.pi * tuning.best_fc_hz) ** 2)
    (lo, hi), = tuning.avoid_hz
    assert lo < 144.4 < hi
    for fc in (lo * 0.97, hi * 1.03):
        assert evaluate_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                                  ComponentSpec(mu=0.01, fc_hz=fc)).sigma < tuning.allowable
    with pytest.raises(InputError, match=r'allowable must be finite and positive'):
        tune_connection(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                        fc_bounds_hz=(60.0, 400.0), mu=0.01, allowable=-1.0)


def test_test_spec_envelopes_the_interface_psd(truss, paper_psd):
    load = evaluate_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                              ComponentSpec(mu=0.01, fc_hz=144.4))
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
    load = evaluate_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                              ComponentSpec(mu=0.01, fc_hz=144.4))
    mass = load.case.component_mass
    assert load.interface_force_rms == pytest.approx(mass * load.sigma)
    f = load.freq_hz
    force_ms = np.sum(0.5 * (load.interface_force_psd[1:] + load.interface_force_psd[:-1])
                      * np.diff(f))
    assert np.sqrt(force_ms) == pytest.approx(load.interface_force_rms, rel=0.01)


def test_tuning_says_when_the_least_sigma_is_a_bound(truss, paper_psd):
    from randvib_ros.core.errors import RandvibWarning

    soft = tune_connection(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                           fc_bounds_hz=paper_psd.band_hz, mu=0.01)
    assert soft.best_on_bound == 'lower' and soft.best_fc_hz == pytest.approx(1.0, rel=1e-3)
    assert soft.meets_allowable
    inside = tune_connection(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                             fc_bounds_hz=(230.0, 320.0), mu=0.01)
    assert inside.best_on_bound is None and 230 < inside.best_fc_hz < 320
    # Above the band's top mode sigma still falls toward stiffer connections: the bound.
    with pytest.warns(RandvibWarning, match='fc range 600-900 Hz lies outside the PSD band'):
        stiff = tune_connection(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                                fc_bounds_hz=(600.0, 900.0), mu=0.01, allowable=5 * 9.80665)
    assert stiff.best_on_bound == 'upper'
    assert not stiff.meets_allowable and stiff.best_sigma > stiff.allowable
    assert stiff.avoid_hz == [stiff.fc_bounds_hz]                   # the whole range


def test_an_fc_range_outside_the_band_warns_and_drops_what_does_not_apply(truss, paper_psd):
    from randvib_ros.core.errors import RandvibWarning

    with pytest.warns(RandvibWarning, match=r'^fc range 600-700 Hz lies outside the PSD band '
                                            r"1-500 Hz: Miles' estimate is zero there$"):
        curve = mass_acceleration_curve(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                                        mu=[1e-3], fc_bounds_hz=(600.0, 700.0))
    assert curve.miles_sigma == 0 and not curve.miles_applies
    assert curve.asymptote is None                   # mode 3 (144 Hz) is not in the range
    assert curve.fc_bounds_hz == (600.0, 700.0)
    with pytest.warns(RandvibWarning, match='fc range 300-700 Hz reaches outside'):
        partly = mass_acceleration_curve(truss, paper_psd, PlacementSpec(node_id=8,
                                                                         direction='x'),
                                                           mu=[1e-3], fc_bounds_hz=(300.0, 700.0))
    assert partly.miles_applies and partly.asymptote is None


def test_derived_test_spec_follows_the_gevs_conventions(truss):
    from randvib_ros.core.design import (
        TEST_SPEC_MAX_SLOPE_DB_PER_OCTAVE,
        WORKMANSHIP_FLOOR,
        derive_test_spec,
    )
    from randvib_ros.core.psd import preset_psd

    gevs = preset_psd('gevs-qual')
    load = evaluate_component(truss, gevs, PlacementSpec(node_id=8, direction='x'),
                              ComponentSpec(mu=0.01, fc_hz=144.4))
    f, mount = load.freq_hz, load.interface_psd
    bare = envelope_spec(f, mount, 6)
    assert np.min(bare.slopes_db_per_octave) < -40          # what a controller refuses
    for floor in (WORKMANSHIP_FLOOR, None):
        derived = derive_test_spec(f, mount, 6, floor=floor)
        spec = derived.spec
        assert len(spec.freq_hz) <= 6 and spec.band_hz == (20.0, 2000.0)
        assert np.all(np.abs(spec.slopes_db_per_octave)
                      <= TEST_SPEC_MAX_SLOPE_DB_PER_OCTAVE * (1 + 1e-9))
        assert np.all(spec(f) >= mount * (1 - 1e-9))
        assert derived.covered_mean_square == pytest.approx(load.interface_sigma**2, rel=0.01)
        assert derived.mean_square_ratio > 1
        assert derived.notes[0].startswith('enveloping in ')
    # Without a floor, the limit replaces the mount PSD's steep roll-off, and says so.
    assert derived.slope_limited and derived.unlimited_slope_db_per_octave < -25
    assert any(note.startswith('slopes held within +/-25 dB/oct') for note in derived.notes)
    floored = derive_test_spec(f, mount, 6)
    inside = (f >= 20) & (f <= 2000)
    assert np.all(floored.spec(f[inside]) >= WORKMANSHIP_FLOOR(f[inside]) * (1 - 1e-9))
    assert floored.floor_raised_hz and floored.floor_raised_hz[-1][1] == 2000.0
    assert floored.spec.level[-1] == pytest.approx(WORKMANSHIP_FLOOR(2000.0))   # not 7.7e-7
    assert any(note.startswith('raised to the floor') for note in floored.notes)
    for count in (1, 13, 1000):
        with pytest.raises(InputError, match=rf'^test_spec breakpoints must be from 2 to 12 '
                                             rf'\[-\], got {count}$'):
            derive_test_spec(f, mount, count)


def test_workmanship_floor_is_the_standards_6_8_grms():
    from randvib_ros.core.design import WORKMANSHIP_FLOOR

    assert accel_to_g(WORKMANSHIP_FLOOR.rms()) == pytest.approx(6.78, abs=0.01)
    assert WORKMANSHIP_FLOOR.slopes_db_per_octave.tolist() == pytest.approx([3.01, 0, -3.01],
                                                                            abs=0.01)
