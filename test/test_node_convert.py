"""The node's pure layer: parameter validation and message <-> core conversions (no graph)."""

import array

import numpy as np
import pytest
from randvib_interfaces.action import Sweep
from randvib_interfaces.msg import SweepResult
from randvib_interfaces.srv import EvaluateComponent

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.errors import InputError, RandvibError
from randvib_ros.core.sweep import sweep_component
from randvib_ros.io.modal_file import write_modal_file
from randvib_ros.io.report import load_to_dict, sweep_to_dict
from randvib_ros.node.convert import (
    goal_to_kwargs,
    grid_from_sweep_result,
    message_to_dict,
    model_hash,
    model_info_from_model,
    request_to_kwargs,
    response_from_error,
    response_from_load,
    sweep_result_from_grid,
)
from randvib_ros.node.settings import (
    PARAMETER_DEFAULTS,
    PARAMETERS,
    settings_from_parameters,
)


@pytest.fixture(scope='module')
def defaults():
    return settings_from_parameters({})


def test_defaults_are_the_design_defaults(defaults):
    assert defaults.values() == {'model': 'builtin:paper_truss', 'psd': 'paper',
                                 'damping_ratio': 0.05, 'modes': 'all', 'method': 'modal',
                                 'max_sweep_points': 1_000_000,
                                 'max_sweep_memory': 1 << 30, 'log_path': '',
                                 'log_max_size': 0, 'log_max_duration': 0.0,
                                 'service_introspection': 'off'}
    assert [p.name for p in PARAMETERS] == ['model', 'psd', 'damping_ratio', 'modes', 'method',
                                            'max_sweep_points', 'max_sweep_memory',
                                            'log_path', 'log_max_size',
                                            'log_max_duration', 'service_introspection']
    assert all('[' in p.description for p in PARAMETERS if not isinstance(p.default, str))
    assert defaults.model.source == 'builtin:paper_truss'
    assert defaults.psd.band_hz == (1.0, 500.0)


@pytest.mark.parametrize('name, value, match', [
    ('model', 'builtin:nope', r'^model must be one of builtin:paper_truss'),
    ('psd', 'bogus', r'^psd must be a preset'),
    ('psd', '20:abc', r'^psd breakpoints must read'),
    ('damping_ratio', 0.0, r'^damping_ratio must be in \(0, 1\), got 0\.0'),
    ('damping_ratio', 1.0, r'^damping_ratio must be in \(0, 1\), got 1\.0'),
    ('modes', '1-x', r"^modes must be 'all', 'auto' or 1-based mode numbers"),
    ('modes', '1-25', r'^modes must be 1-based mode numbers from 1 to 24 '
                      r"\(builtin:paper_truss\), got '1-25'"),
    ('method', 'exact', r"^method must be one of modal, paper, receptance, got 'exact'"),
])
def test_bad_parameters_are_refused_with_a_reason(name, value, match):
    with pytest.raises(RandvibError, match=match):
        settings_from_parameters({name: value})


def test_good_parameters_resolve(defaults):
    settings = settings_from_parameters({'psd': '20:0.01,80:0.04,500:0.04', 'modes': ' auto ',
                                         'damping_ratio': 0.02, 'method': 'paper'})
    assert settings.psd.band_hz == (20.0, 500.0)
    assert settings.modes == 'auto' and settings.method == 'paper'
    assert settings.damping_ratio == 0.02
    assert settings.model is defaults.model           # cached, not reloaded
    assert set(settings.values()) == set(PARAMETER_DEFAULTS)


def test_request_overrides_fall_back_to_the_parameters(defaults):
    request = EvaluateComponent.Request(node_id=8, direction='x', hard_mounted_frequency=144.4,
                                        mass_ratio=0.001)
    kwargs = request_to_kwargs(request, defaults)
    assert kwargs == {'node_id': 8, 'direction': 'x', 'excitation': '',
                      'hard_mounted_frequency_hz': 144.4, 'component_mass': 0.0,
                      'mass_ratio': 0.001, 'damping': 0.05, 'modes': 'all',
                      'method': 'modal'}
    request.damping_ratio, request.modes, request.method = 0.03, '1-9', 'paper'
    kwargs = request_to_kwargs(request, defaults)
    assert (kwargs['damping'], kwargs['modes'], kwargs['method']) == (0.03, '1-9', 'paper')


def test_response_carries_the_core_result_in_g(truss, paper_psd, defaults):
    request = EvaluateComponent.Request(node_id=8, direction='x', hard_mounted_frequency=144.4,
                                        component_mass=0.5, damping_ratio=0.04)
    load = evaluate_component(truss, paper_psd, **request_to_kwargs(request, defaults))
    response = response_from_load(load)
    expected = load_to_dict(load)
    assert response.success and response.message == ''
    for field in ('sigma_g', 'miles_sigma_g', 'miles_ratio', 'interface_sigma_g',
                  'bare_sigma_g', 'modes_used', 'coupled_frequencies_hz', 'warnings'):
        assert message_to_dict(response)[field] == expected[field], field
    # One name per quantity: peak_g is the 3-sigma peak, expected_peak_g the expected
    # largest peak over peak_duration_s, as the command line's JSON names them.
    assert response.peak_g == expected['peak_3sigma_g'] == 3 * expected['sigma_g']
    assert response.expected_peak_g == expected['expected_peak_g'] > response.peak_g
    assert response.peak_duration_s == expected['peak_duration_s'] == 120.0
    assert response.component_mass_used == 0.5
    assert response.mass_ratio_used == expected['mass_ratio']
    assert list(response.frequency_hz) == expected['frequency_hz']
    assert list(response.interface_psd) == expected['interface_psd_g2_per_hz']
    assert list(response.component_psd) == expected['component_psd_g2_per_hz']
    # 48 points per octave over the PSD band, 1-500 Hz
    assert len(response.frequency_hz) == int(np.ceil(48 * np.log2(500))) + 1
    assert isinstance(response.frequency_hz, array.array)


def test_warnings_reach_the_response(truss, paper_psd, defaults):
    request = EvaluateComponent.Request(node_id=8, direction='x', hard_mounted_frequency=900.0,
                                        mass_ratio=0.01)
    with pytest.warns(UserWarning, match='outside the PSD band'):
        load = evaluate_component(truss, paper_psd, **request_to_kwargs(request, defaults))
    assert response_from_load(load).warnings == list(load.warnings)
    assert 'outside the PSD band' in response_from_load(load).warnings[0]


def test_error_response():
    response = response_from_error('node_id must be a free node of the model (2-13), got 99')
    assert not response.success
    assert response.message.startswith('node_id must')
    assert response.sigma_g == 0.0 and len(response.frequency_hz) == 0


def test_sweep_result_layout(truss, paper_psd, defaults):
    goal = Sweep.Goal(node_id=8, direction='x', fc_hz=[60.0, 144.4, 300.0],
                      mu=[0.001, 0.1], method='paper')
    kwargs = goal_to_kwargs(goal, defaults)
    assert kwargs['damping'] == 0.05 and kwargs['method'] == 'paper'
    assert kwargs['modes'] == 'all' and kwargs['excitation'] == ''
    grid = sweep_component(truss, paper_psd, **kwargs)
    result = sweep_result_from_grid(grid, goal, kwargs, truss.source)
    expected = sweep_to_dict(grid)
    assert isinstance(result, SweepResult)
    assert list(result.sigma_g) == [v for row in expected['sigma_g'] for v in row]  # row-major
    assert list(result.miles_sigma_g) == [v for row in expected['miles_sigma_g'] for v in row]
    assert list(result.envelope_sigma_g) == expected['envelope_sigma_g']
    assert list(result.envelope_fc_hz) == expected['envelope_fc_hz']
    assert list(result.component_mass) == expected['component_mass_kg']
    assert list(result.fc_hz) == expected['fc_hz'] and list(result.mu) == expected['mu']
    assert result.method == 'paper' and result.damping_ratio == 0.05
    assert result.model_source == 'builtin:paper_truss'
    assert list(result.modes_used) == list(range(1, 25))
    back = grid_from_sweep_result(result)
    for name in ('sigma', 'miles_sigma', 'envelope_sigma'):
        np.testing.assert_allclose(getattr(back, name), getattr(grid, name), rtol=1e-15)
    for name in ('fc_hz', 'mu', 'component_mass', 'envelope_fc_hz'):
        assert np.array_equal(getattr(back, name), getattr(grid, name))
    assert back.modes_used == grid.modes_used and back.method == grid.method


def test_model_info(truss, tmp_path):
    info = model_info_from_model(truss)
    assert info.source == 'builtin:paper_truss' and info.mode_count == 24
    assert info.total_mass == truss.total_mass
    assert list(info.frequencies_hz) == truss.frequencies_hz.tolist()
    assert list(info.effective_mass_x) == truss.effective_mass[:, 0].tolist()
    assert list(info.effective_mass_z) == [0.0] * 24   # a plane truss
    assert list(info.node_ids) == list(range(2, 14))
    # the hash is the content hash a modal file of the same model records
    assert info.model_hash == model_hash(truss) == write_modal_file(truss, tmp_path / 'm.npz')


def test_message_to_dict_nests_and_flattens():
    result = SweepResult(fc_hz=[1.0, 2.0], modes_used=[3], node_id=4)
    result.stamp.sec = 7
    data = message_to_dict(result)
    assert data['stamp'] == {'sec': 7, 'nanosec': 0}
    assert data['fc_hz'] == [1.0, 2.0] and data['modes_used'] == [3] and data['node_id'] == 4
    assert list(data) == list(SweepResult.get_fields_and_field_types())


def test_core_rejections_are_input_errors(truss, paper_psd, defaults):
    request = EvaluateComponent.Request(node_id=8, direction='x', hard_mounted_frequency=144.4,
                                        component_mass=0.5, mass_ratio=0.01)
    with pytest.raises(InputError, match='exactly one of the two'):
        evaluate_component(truss, paper_psd, **request_to_kwargs(request, defaults))


def test_verify_compares_only_the_fields_a_log_has(truss, paper_psd, defaults):
    from types import SimpleNamespace

    from randvib_ros.node.bag import compared_fields

    request = EvaluateComponent.Request(node_id=8, direction='x', hard_mounted_frequency=144.4,
                                        mass_ratio=0.001)
    recomputed = response_from_load(evaluate_component(truss, paper_psd,
                                                       **request_to_kwargs(request, defaults)))
    fields = list(recomputed.get_fields_and_field_types())
    assert compared_fields(recomputed, recomputed) == (fields, [])
    # A log recorded before the expected peak was part of the response.
    older = SimpleNamespace(**{name: getattr(recomputed, name) for name in fields
                               if name not in ('expected_peak_g', 'peak_duration_s')})
    assert compared_fields(recomputed, older) == (
        [n for n in fields if n not in ('expected_peak_g', 'peak_duration_s')],
        ['expected_peak_g', 'peak_duration_s'])
