"""evaluate_component: request validation, warnings, outputs and their consistency."""

import math
import tracemalloc

import numpy as np
import pytest
from specs import specs

from randvib_ros.core.analysis import evaluate_component, resolve_case
from randvib_ros.core.coupled import bare_transfer, flat_psd_response
from randvib_ros.core.damping import Damping
from randvib_ros.core.errors import InputError, RandvibWarning
from randvib_ros.core.estimates import expected_peak_factor, miles_rms
from randvib_ros.core.methods import method_named
from randvib_ros.core.methods.modal import CoupledModalMethod
from randvib_ros.core.methods.receptance import ReceptanceMethod
from randvib_ros.core.placement import (
    PlacementCache,
    PlacementSpec,
    default_output_grid,
    placement_key,
)
from randvib_ros.core.psd import PsdSpec
from randvib_ros.core.spectral import integrate_adaptive, spectral_moments
from randvib_ros.core.units import accel_to_g
from randvib_ros.io.psd_files import resolve_psd

CASE_A = dict(node_id=8, direction='x', fc_hz=144.4, mu=0.001)


def transfers(case):
    """The component's, its mount's and the bare mount's transfers of a case."""
    (component, mount), _ = method_named(case.method).transfers(case)
    return component, mount, bare_transfer(*case.placement.structure, case.damping)


def evaluate(truss, psd, freq_hz=None, **changes):
    return evaluate_component(truss, psd, *specs(**{**CASE_A, **changes}), freq_hz=freq_hz)


@pytest.mark.parametrize('changes, message', [
    (dict(mu=-0.01), r'mu must be in \(0, 1\] \[-\], got -0.01'),
    (dict(mu=math.nan), r'mu must be in \(0, 1\] \[-\], got nan'),
    (dict(mu=1.5), r'mu must be in \(0, 1\] \[-\], got 1.5'),
    (dict(mu=math.inf), r'mu must be .* got inf'),
    (dict(mu=None, component_mass=-2.0),
     r'component_mass must be finite and positive \[kg\], got -2.0'),
    (dict(mu=None, component_mass=math.nan), r'component_mass must be .* got nan'),
    (dict(mu=None, component_mass=math.inf), r'component_mass must be .* got inf'),
    (dict(mu=None, component_mass=100.0),
     r'component_mass must be at most 1 x the structure mass \(71.51 kg\), got 100.0'),
    (dict(mu=0.0), r'component_mass or mu must be given, exactly one of the '
                           r'two greater than zero, got \{component_mass=None, mu=0.0\}'),
    (dict(component_mass=1.0), r'exactly one of the two greater than zero'),
    (dict(fc_hz=0.0),
     r'fc_hz must be finite and positive \[Hz\], got 0.0'),
    (dict(fc_hz=-5.0), r'fc_hz must be .* got -5.0'),
    (dict(fc_hz=math.nan), r'fc_hz must be .* got nan'),
    (dict(fc_hz=math.inf), r'fc_hz must be .* got inf'),
    (dict(node_id=42), r'node_id must be a free node of the model \(2-13\), got 42'),
    (dict(node_id=14), r'node_id must be a free node of the model \(2-13\), got 14'),
    (dict(direction='z'), r"direction must be one of the free axes of node 8 \(xy\), got 'z'"),
    (dict(direction='up'), r"direction must be one of 'x', 'y', 'z', got 'up'"),
    (dict(excitation='z'), r"excitation_direction must be an axis the model has \(xy\), got 'z'"),
    (dict(excitation='0,0,0'), r"excitation_direction must be a finite non-zero vector, got "
                               r"'0,0,0'"),
    (dict(excitation='sideways'), r'excitation_direction must be x, y, z, a combination'),
    (dict(damping=0.0), r'damping_ratio must be in \(0, 1\), got 0.0'),
    (dict(damping=1.2), r'damping_ratio must be in \(0, 1\), got 1.2'),
    (dict(method='exact'), r"method must be one of modal, paper, receptance, got 'exact'"),
    (dict(modes='lots'), r"modes must be 'all', 'auto' or 1-based mode numbers"),
])
def test_bad_requests_name_field_rule_and_value(truss, paper_psd, changes, message):
    with pytest.raises(InputError, match=message):
        evaluate(truss, paper_psd, **changes)


def test_errors_are_one_line_value_errors(truss, paper_psd):
    with pytest.raises(ValueError) as info:
        evaluate(truss, paper_psd, mu=-1.0)
    assert '\n' not in str(info.value)


def test_fc_outside_band_warns_and_still_answers(truss, paper_psd):
    with pytest.warns(RandvibWarning, match=r'fc_hz 800 Hz lies outside the '
                                            r'PSD band 1-500 Hz'):
        load = evaluate(truss, paper_psd, fc_hz=800.0)
    assert load.miles_sigma == 0.0 and load.sigma > 0
    assert len(load.warnings) == 1


def test_coarse_user_grid_warns(truss, paper_psd):
    with pytest.warns(RandvibWarning, match='freq_hz spacing .* coarser than half its '
                                            'half-power width'):
        load = evaluate(truss, paper_psd, freq_hz=np.arange(1.0, 501.0, 5.0))
    fine = evaluate(truss, paper_psd)
    assert load.sigma == fine.sigma          # RMS never depends on the output grid


def test_default_grid_is_48_per_octave(paper_psd):
    grid = default_output_grid(paper_psd)
    assert grid[0] == 1.0 and grid[-1] == pytest.approx(500.0)
    assert np.log2(grid[1] / grid[0]) <= 1 / 48 + 1e-12
    assert len(grid) == math.ceil(48 * math.log2(500)) + 1


def test_mass_and_ratio_give_the_same_answer(truss, paper_psd):
    by_ratio = evaluate(truss, paper_psd)
    by_mass = evaluate(truss, paper_psd, mu=None, component_mass=0.001 * truss.total_mass)
    assert by_mass.sigma == pytest.approx(by_ratio.sigma, rel=1e-14)
    assert by_mass.case.component_mass == pytest.approx(0.07151, abs=1e-5)


def test_sigma_is_the_integral_of_the_component_psd(truss, paper_psd):
    load = evaluate(truss, paper_psd)
    component, mount, bare = transfers(load.case)
    for transfer, sigma in ((component, load.sigma), (mount, load.interface_sigma),
                            (bare, load.bare_sigma)):
        numeric = integrate_adaptive(lambda f, h=transfer: np.abs(h(f)[0]) ** 2 * paper_psd(f),
                                     np.unique(np.r_[1.0, 500.0, load.coupled_frequencies_hz[
                                         load.coupled_frequencies_hz < 500]]), rtol=1e-11)
        assert sigma == pytest.approx(math.sqrt(numeric), rel=1e-8)
    # The returned PSD arrays are |H|^2 S on the grid.
    np.testing.assert_allclose(load.component_psd,
                               np.abs(component(load.freq_hz)[0]) ** 2 * load.input_psd)


def test_eq26_interface_psd_dips_at_the_component_frequency(truss, paper_psd):
    load = evaluate(truss, paper_psd, method='paper', mu=0.05)
    k = np.argmin(np.abs(load.freq_hz - 144.4))
    assert load.interface_psd[k] < 0.2 * load.bare_psd[k]


def test_miles_uses_the_bare_mount_psd_at_fc(truss, paper_psd):
    load = evaluate(truss, paper_psd)
    _, _, bare = transfers(load.case)
    s_yc = abs(bare([144.4])[0, 0]) ** 2 * paper_psd(144.4)
    assert load.miles_sigma == pytest.approx(miles_rms(144.4, s_yc, 10.0), rel=1e-14)
    assert load.miles_ratio == pytest.approx(load.miles_sigma / load.sigma)


def test_peaks(truss, paper_psd):
    load = evaluate(truss, paper_psd)
    assert load.peak_3sigma == pytest.approx(3 * load.sigma)
    # A narrow-band response near the 141/148 Hz coupled pair crosses zero near that rate.
    assert 100 < load.zero_crossing_rate_hz < 250
    factor = expected_peak_factor(load.zero_crossing_rate_hz, 120.0)
    assert load.expected_peak == pytest.approx(factor * load.sigma)
    assert 4.0 < factor < 5.0      # sqrt(2 ln(nu T)) + gamma/sqrt(...) for nu T ~ 2e4
    with pytest.raises(InputError, match=r'duration must be positive \[s\], got -1.0'):
        expected_peak_factor(100.0, -1.0)


def test_damping_table_equals_constant_when_flat(truss, paper_psd):
    flat = Damping(np.array([1.0, 1000.0]), np.array([0.05, 0.05]))
    assert evaluate(truss, paper_psd, damping=flat).sigma == pytest.approx(
        evaluate(truss, paper_psd).sigma, rel=1e-14)
    rising = Damping(np.array([10.0, 500.0]), np.array([0.02, 0.08]))
    assert evaluate(truss, paper_psd, damping=rising).sigma != pytest.approx(
        evaluate(truss, paper_psd).sigma, rel=1e-3)


def test_uncorrelated_inputs_add_in_mean_square(truss, paper_psd):
    both = evaluate(truss, paper_psd, excitation='xy')
    x = evaluate(truss, paper_psd, excitation='x')
    y = evaluate(truss, paper_psd, excitation='y')
    assert both.sigma == pytest.approx(math.hypot(x.sigma, y.sigma), rel=1e-12)
    assert both.case.excitation.shape == (2, 3)
    assert evaluate(truss, paper_psd, excitation='xyz').sigma == pytest.approx(both.sigma)


def test_direction_vector_is_normalised(truss, paper_psd):
    diagonal = evaluate(truss, paper_psd, excitation='1,1,0')
    again = evaluate(truss, paper_psd, excitation=[3.0, 3.0, 0.0])
    assert diagonal.sigma == pytest.approx(again.sigma, rel=1e-14)
    np.testing.assert_allclose(diagonal.case.excitation, [[2**-0.5, 2**-0.5, 0.0]])


def test_component_across_the_excitation_is_low(truss, paper_psd):
    along = evaluate(truss, paper_psd, excitation='x', direction='x')
    across = evaluate(truss, paper_psd, excitation='y', direction='x')
    assert accel_to_g(across.sigma) < 0.2 * accel_to_g(along.sigma)


def test_case_a_coupled_frequencies_split_around_mode_3(truss, paper_psd):
    load = evaluate(truss, paper_psd)
    assert len(load.coupled_frequencies_hz) == 25
    pair = load.coupled_frequencies_hz[2:4]
    assert pair[0] < 144.4 < pair[1] and pair[1] - pair[0] < 10


PLACEMENTS = [dict(node_id=8, direction='x'), dict(node_id=8, direction='y'),
              dict(node_id=11, direction='y', excitation='x'),
              dict(node_id=8, direction='x', damping=0.02),
              dict(node_id=8, direction='x', modes=[3, 4]),
              dict(node_id=8, direction='x', method='paper'),
              dict(node_id=8, direction='x', method='receptance')]


def test_placement_cache_answers_as_a_fresh_evaluation(truss, paper_psd):
    cache = PlacementCache(truss, paper_psd, capacity=3)
    fields = ['sigma', 'interface_sigma', 'bare_sigma', 'miles_sigma', 'zero_crossing_rate_hz',
              'bare_psd', 'interface_psd', 'component_psd', 'input_psd', 'freq_hz']
    for round_ in range(2):                       # the second round hits and evicts entries
        for k, where in enumerate(PLACEMENTS):
            component = dict(fc_hz=60.0 + 40 * k + round_, mu=0.002 * (k + 1))
            cached = evaluate_component(truss, paper_psd, *specs(**where, **component),
                                        placements=cache)
            fresh = evaluate_component(truss, paper_psd, *specs(**where, **component))
            for name in fields:
                np.testing.assert_array_equal(getattr(cached, name), getattr(fresh, name),
                                              err_msg=f'{name} at {where}')
            assert len(cache._entries) <= 3


def test_placement_cache_keys_on_the_parsed_placement(truss, paper_psd):
    # It keyed on the raw strings: 300 valid requests whose modes were padded to 8 MB took
    # a node to 2.35 GB. One placement written many ways is one entry holding no request text.
    cache = PlacementCache(truss, paper_psd)
    spellings = [dict(direction=d, excitation=e, modes=m, damping=z, method='modal')
                 for d in ('x', ' X ', 'x\t') for e in ('', 'x', 'X', '1,0,0', ' 2 , 0 , 0 ')
                 for m in ('1-24', '24-24,1-23', ','.join(str(n) for n in range(24, 0, -1)),
                           ' ' * 9000 + '1-24', [*range(1, 25)], tuple(range(24, 0, -1)))
                 for z in (0.05, np.float64(0.05))]
    tracemalloc.start()
    try:
        loads = [evaluate_component(truss, paper_psd, *specs(node_id=8, fc_hz=144.4, mu=0.001,
                                                             **where), placements=cache)
                 for where in spellings]
        held = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert len(cache._entries) == 1 and len(spellings) == 180
    assert len({load.sigma for load in loads}) == 1
    key = next(iter(cache._entries))
    assert not any(isinstance(part, str) and len(part) > 10 for part in key), key
    assert held < 2e6, held
    assert placement_key(truss, PlacementSpec(8, 'x', modes='all')) != placement_key(
        truss, PlacementSpec(8, 'x', modes='1-24'))            # 'all' is not a list


def test_placement_cache_arrays_are_read_only_and_tied_to_their_model(truss, paper_psd):
    cache = PlacementCache(truss, paper_psd)
    load = evaluate_component(truss, paper_psd, *specs(**CASE_A), placements=cache)
    with pytest.raises(ValueError):
        load.bare_psd[0] = 0.0
    other_psd = resolve_psd('gevs-qual')
    with pytest.raises(InputError, match='placements must belong to the model and PSD'):
        evaluate_component(truss, other_psd, *specs(**CASE_A), placements=cache)


@pytest.mark.parametrize('method', ['modal', 'paper'])
@pytest.mark.parametrize('where', [dict(node_id=8, direction='x'),
                                   dict(node_id=5, direction='y', excitation='xy',
                                        damping=((10.0, 400.0), (0.02, 0.06)))])
def test_flat_psd_shortcut_gives_the_transfers_answer_exactly(truss, method, where):
    # Two flat segments at one level: the compiled shortcut that `coupled_response` takes
    # against the transfers it bypasses, integrated and evaluated one by one.
    psd = PsdSpec(np.array([5.0, 80.0, 700.0]), np.full(3, 3.0))
    grid = default_output_grid(psd)
    input_psd = psd(grid)
    for fc, mu in ((12.0, 1e-4), (144.4, 0.001), (333.0, 0.3), (650.0, 1.0)):
        case, _ = resolve_case(truss, psd, *specs(fc_hz=fc, mu=mu, method=method, **where))
        shortcut = flat_psd_response(case.placement.coupled_system, case.damping,
                                     method == 'paper', case.component_mass, fc,
                                     psd.flat_segments, grid, input_psd)
        assert shortcut is not None                   # solved without the dense solver
        pair, coupled = method_named(method).transfers(case)
        moments = spectral_moments(pair, psd, (0, 2)).sum(axis=-1)
        expected = (moments[0, 0], moments[0, 1], moments[1, 0], coupled.frequencies_hz,
                    *(pair.power(grid).sum(axis=-2) * input_psd))
        assert psd.is_flat and len(shortcut) == len(expected)
        for name, got, value in zip(('mean square', 'mount mean square', 'second moment',
                                     'coupled frequencies', 'component psd', 'mount psd'),
                                    shortcut, expected):
            np.testing.assert_array_equal(got, value, err_msg=f'{name} at f_c {fc}, mu {mu}')


def test_evaluations_on_a_flat_psd_take_the_shortcut(truss, paper_psd, monkeypatch):
    def no_transfers(self, case):
        raise AssertionError('the transfers were formed')

    monkeypatch.setattr(CoupledModalMethod, 'transfers', no_transfers)
    monkeypatch.setattr(ReceptanceMethod, 'transfers', no_transfers)
    for method in ('modal', 'paper'):
        assert evaluate(truss, paper_psd, method=method).sigma > 0
    with pytest.raises(AssertionError, match='the transfers were formed'):
        evaluate(truss, paper_psd, method='receptance')
    with pytest.raises(AssertionError, match='the transfers were formed'):
        evaluate(truss, resolve_psd('gevs-qual'))                 # sloped segments


def test_placement_cache_remembers_spellings_within_its_bound(truss, paper_psd):
    from randvib_ros.core.placement import KEYS_PER_ENTRY, PlacementCache

    cache = PlacementCache(truss, paper_psd, capacity=2)
    first = cache.resolve(PlacementSpec(node_id=8, direction='x'))
    spellings = [' x', 'x ', 'X', ' X ', '\tx'] + [' ' * n + 'x' for n in range(2, 20)]
    for direction in spellings:
        assert cache.resolve(PlacementSpec(node_id=8, direction=direction)) is first
    assert len(cache._keys) <= KEYS_PER_ENTRY * cache.capacity
    # A spec that cannot be hashed (modes as a list) is normalised each time, to the same key.
    listed = cache.resolve(PlacementSpec(node_id=8, direction='x', modes=[1, 2, 3]))
    assert cache.resolve(PlacementSpec(node_id=8, direction='x', modes='1-3')) is listed
