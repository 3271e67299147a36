"""The node's pure layer: parameter validation and message <-> core conversions (no graph)."""

import array
import json
import os
import re
import tracemalloc

import numpy as np
import pytest
from randvib_interfaces.action import Sweep
from randvib_interfaces.msg import SweepResult
from randvib_interfaces.srv import EvaluateComponent

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.errors import InputError, ModelError, RandvibError
from randvib_ros.core.placement import PlacementSpec
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.sweep import sweep_component
from randvib_ros.io import fe_files
from randvib_ros.io.modal_file import write_modal_file
from randvib_ros.io.models import DEFAULT_MODEL, load_fe_model
from randvib_ros.io.report import load_to_dict, sweep_to_dict
from randvib_ros.messages.convert import (
    goal_to_sweep,
    grid_from_sweep_result,
    message_to_dict,
    model_hash,
    model_info_from_model,
    request_to_specs,
    response_from_error,
    response_from_load,
    service_text,
    sweep_result_from_grid,
)
from randvib_ros.messages.settings import (
    PARAMETER_DEFAULTS,
    PARAMETERS,
    converted_value,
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
                                 'log_flush': 'chunk', 'service_introspection': 'off',
                                 'data_dir': '', 'log_dir': ''}
    assert [p.name for p in PARAMETERS] == ['model', 'psd', 'damping_ratio', 'modes', 'method',
                                            'max_sweep_points', 'max_sweep_memory',
                                            'log_path', 'log_max_size',
                                            'log_max_duration', 'log_flush',
                                            'service_introspection', 'data_dir', 'log_dir']
    assert all('[' in p.description for p in PARAMETERS if not isinstance(p.default, str))
    assert defaults.model.source == 'builtin:paper_truss'
    assert defaults.psd.band_hz == (1.0, 500.0)


@pytest.mark.parametrize('name, value, match', [
    ('model', 'builtin:nope', r'^model must be one of builtin:paper_truss'),
    ('psd', 'bogus', r'^psd must be a preset'),
    ('psd', '20:abc', r'^psd breakpoints must read'),
    ('damping_ratio', 0.0, r'^damping_ratio must be a number in \(0, 1\), ends excluded, '
                           r'got 0\.0$'),
    ('damping_ratio', 1.0, r'^damping_ratio must be a number in \(0, 1\), ends excluded, '
                           r'got 1\.0$'),
    ('modes', '1-x', r"^modes must be 'all', 'auto' or 1-based mode numbers"),
    ('modes', '1-25', r'^modes must be 1-based mode numbers from 1 to 24 '
                      r"\(builtin:paper_truss\), got '1-25'"),
    ('method', 'exact', r"^method must be one of modal, paper, receptance, got 'exact'"),
])
def test_bad_parameters_are_refused_with_a_reason(name, value, match):
    with pytest.raises(RandvibError, match=match):
        settings_from_parameters({name: value})


@pytest.mark.parametrize('name, value, converted', [
    ('log_max_duration', 600, 600.0),            # an integer for a double: the same number
    ('log_max_duration', 600.5, 600.5),
    ('modes', 3, '3'),                            # for text: its digits
    ('modes', '1-5', '1-5'),
    ('max_sweep_points', 1000, 1000),
    ('max_sweep_points', 1e6, None),              # a double for an integer: refused
    ('damping_ratio', 'high', None),
    ('damping_ratio', True, None),                # booleans are no numbers here
    ('modes', 1.5, None),                         # a double's text is not what was typed
    ('modes', [1, 2], None),
])
def test_start_up_values_convert_only_without_loss(name, value, converted):
    spec = {p.name: p for p in PARAMETERS}[name]
    result = converted_value(spec, value)
    assert result == converted and type(result) is type(converted)


def test_each_parameter_states_its_rule_with_its_type():
    rules = {p.name: p.constraints for p in PARAMETERS}
    assert rules['damping_ratio'] == 'a number in (0, 1), ends excluded'
    assert rules['max_sweep_points'] == 'an integer from 1 to 10000000'
    assert rules['method'] == 'one of modal, paper, receptance'
    assert rules['log_max_duration'] == '0 or a number from 1 to 1e9 [s]'


@pytest.mark.parametrize('name, refused, accepted', [
    ('damping_ratio', [0.0, 1.0, -0.5], [1e-3, 0.999]),
    ('max_sweep_points', [0, 10_000_001, 2.0, True], [1, 10_000_000]),
    ('max_sweep_memory', [(64 << 20) - 1, (1 << 40) + 1], [64 << 20, 1 << 40]),
    ('log_max_size', [-1, 1, (1 << 20) - 1, 2**62 + 1], [0, 1 << 20, 2**62]),
    ('log_max_duration', [-0.5, 0.5, 1.1e9], [0.0, 0, 1.0, 1e9]),
    ('method', ['exact', ''], ['modal', ' paper ']),
    ('log_flush', ['always'], ['chunk', 'fsync']),
    ('service_introspection', ['all'], ['off', 'contents']),
])
def test_a_refusal_states_the_descriptor_rule(name, refused, accepted):
    """The check, the message and the descriptor come from one rule: they cannot disagree."""
    spec = next(p for p in PARAMETERS if p.name == name)
    for value in refused:
        with pytest.raises(InputError) as raised:
            settings_from_parameters({name: value})
        assert str(raised.value).startswith(f'{name} must be {spec.constraints}, got ')
    for value in accepted:
        settings_from_parameters({name: value})
    if spec.range is not None:                  # the descriptor's range holds every accepted
        assert all(spec.range[0] <= value <= spec.range[1] for value in accepted)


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
    assert request_to_specs(request, defaults) == (
        PlacementSpec(node_id=8, direction='x', excitation='', damping=0.05, modes='all',
                      method='modal'),
        ComponentSpec(fc_hz=144.4, mu=0.001, component_mass=0.0))
    request.damping_ratio, request.modes, request.method = 0.03, '1-9', 'paper'
    placement, _ = request_to_specs(request, defaults)
    assert (placement.damping, placement.modes, placement.method) == (0.03, '1-9', 'paper')


def test_response_carries_the_core_result_in_g(truss, paper_psd, defaults):
    request = EvaluateComponent.Request(node_id=8, direction='x', hard_mounted_frequency=144.4,
                                        component_mass=0.5, damping_ratio=0.04)
    load = evaluate_component(truss, paper_psd, *request_to_specs(request, defaults))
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
    assert response.mass_ratio_used == expected['mu']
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
        load = evaluate_component(truss, paper_psd, *request_to_specs(request, defaults))
    # The core names its quantities, the service its fields: f_c is hard_mounted_frequency.
    assert load.warnings[0].startswith('fc_hz 900 Hz lies outside the PSD band')
    assert response_from_load(load).warnings == [
        load.warnings[0].replace('fc_hz', 'hard_mounted_frequency')]


def test_service_texts_name_the_service_fields():
    assert service_text('component_mass or mu must be given, exactly one of the two greater '
                        'than zero, got {component_mass=0.0, mu=0.0}') == (
        'component_mass or mass_ratio must be given, exactly one of the two greater than '
        'zero, got {component_mass=0.0, mass_ratio=0.0}')
    assert response_from_error('fc_hz must be finite and positive [Hz], got -1.0').message == (
        'hard_mounted_frequency must be finite and positive [Hz], got -1.0')
    assert service_text('modes must be ..., got [99]') == 'modes must be ..., got [99]'


def test_error_response():
    response = response_from_error('node_id must be a free node of the model (2-13), got 99')
    assert not response.success
    assert response.message.startswith('node_id must')
    assert response.sigma_g == 0.0 and len(response.frequency_hz) == 0


def test_sweep_result_layout(truss, paper_psd, defaults):
    goal = Sweep.Goal(node_id=8, direction='x', fc_hz=[60.0, 144.4, 300.0],
                      mu=[0.001, 0.1], method='paper')
    call = goal_to_sweep(goal, defaults)
    assert call.placement == PlacementSpec(node_id=8, direction='x', excitation='',
                                           damping=0.05, modes='all', method='paper')
    grid = sweep_component(truss, paper_psd, call.placement, fc_hz=call.fc_hz, mu=call.mu)
    result = sweep_result_from_grid(grid, goal, call, truss.source)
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
        evaluate_component(truss, paper_psd, *request_to_specs(request, defaults))


def test_an_oversized_goal_is_refused_before_its_arrays_are_converted(defaults):
    # Each refused 1e7-point goal held about 76 MB: the counts are checked first now.
    goal = Sweep.Goal(node_id=8, direction='x', fc_hz=array.array('d', [100.0]) * 20_000,
                      mu=array.array('d', [0.01]) * 1000)
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match=r"^sweep must have at most 1000000 points "
                                             r"\(fc_hz x mu\), got '20000000 \(20000 x 1000\)'$"):
            goal_to_sweep(goal, defaults)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 100_000, peak                   # not the 160 kB of the arrays, nor a grid
    goal = Sweep.Goal(node_id=8, direction='x' * 257, fc_hz=[100.0], mu=[0.01])
    with pytest.raises(InputError, match=r'^direction must be at most 256 characters, got 257 '
                                         r'characters$'):
        goal_to_sweep(goal, defaults)


@pytest.mark.parametrize('field, limit', [('direction', 256), ('excitation_direction', 256),
                                          ('method', 256), ('modes', 10_000)])
def test_request_strings_are_bounded(defaults, field, limit):
    request = EvaluateComponent.Request(node_id=8, direction='x', hard_mounted_frequency=100.0,
                                        mass_ratio=0.01)
    setattr(request, field, ' ' * limit)
    request_to_specs(request, defaults)                  # at the limit: on to the core
    setattr(request, field, ' ' * (limit + 1))
    with pytest.raises(InputError, match=rf'^{field} must be at most {limit} characters, got '
                                         rf'{limit + 1} characters$'):
        request_to_specs(request, defaults)


@pytest.fixture
def folders(tmp_path, truss):
    data, logs, outside = tmp_path / 'data', tmp_path / 'logs', tmp_path / 'outside'
    for folder in (data, logs, outside):
        folder.mkdir()
    write_modal_file(truss, data / 'truss.npz')
    write_modal_file(truss, outside / 'truss.npz')
    os.symlink(outside / 'truss.npz', data / 'link.npz')
    return data, logs, outside


def test_run_time_files_must_lie_in_the_operator_folders(folders):
    data, logs, outside = folders
    startup = settings_from_parameters({'data_dir': str(data), 'log_dir': str(logs),
                                        'model': str(outside / 'truss.npz')})

    def change(**values):
        merged = {**startup.values(), **values}
        return settings_from_parameters(merged, startup, changed=set(values))

    assert change(model=str(data / 'truss.npz')).model.source == str(data / 'truss.npz')
    assert change(model=str(outside / 'truss.npz')).model is startup.model   # its own value
    assert change(psd='20:0.01,2000:0.01').psd.band_hz == (20.0, 2000.0)
    assert change(log_path=str(logs / 'new' / 'run.mcap')).log_path.endswith('run.mcap')
    assert change(log_path='').log_path == ''
    rule = f'be a built-in model or a path inside data_dir {data} at run time'
    for value in (str(outside / 'other.npz'), str(data / 'link.npz'), '/etc/passwd',
                  str(data / '..' / 'outside' / 'truss.npz'),
                  f'{data / "m.op2"}?mass_matrix={outside / "truss.npz"}'):
        with pytest.raises(InputError, match=rf'^model must {re.escape(rule)}'):
            change(model=value)
    with pytest.raises(InputError, match=rf'^log_path must be empty or a path inside log_dir '
                                         rf'{re.escape(str(logs))} at run time'):
        change(log_path=str(outside / 'run.mcap'))
    assert change(damping_ratio=0.02).model is startup.model              # not read again


def test_without_folders_run_time_changes_name_no_file(folders, truss):
    data, _, outside = folders
    startup = settings_from_parameters({})

    def change(**values):
        return settings_from_parameters({**startup.values(), **values}, startup,
                                        changed=set(values))

    with pytest.raises(InputError, match=r'^model must be a built-in model at run time '
                                         r'\(data_dir is empty: files are named at start-up '
                                         r"only\), got '"):
        change(model=str(data / 'truss.npz'))
    with pytest.raises(InputError, match=r'^psd must be a preset \(paper, gevs-qual, '
                                         r'gevs-acceptance\), breakpoints at run time'):
        change(psd=str(outside / 'spec.csv'))
    with pytest.raises(InputError, match=r'^log_path must be empty at run time \(log_dir is '
                                         r'empty'):
        change(log_path='run.mcap')
    assert change(psd='gevs-qual').psd.band_hz == (20.0, 2000.0)
    assert change(model='builtin:paper_truss').model.mode_count == truss.mode_count


def test_files_named_by_a_run_time_file_are_confined_too(folders):
    # An FE folder inside data_dir whose manifest names a matrix outside it.
    data, _, outside = folders
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), outside / 'fe', 'mtx')
    (data / 'fe').mkdir()
    manifest = json.loads((outside / 'fe' / 'model.json').read_text())
    manifest.update(stiffness=str(outside / 'fe' / 'K.mtx'), mass='../../outside/fe/M.mtx',
                    dofs=str(outside / 'fe' / 'dofs.csv'))
    (data / 'fe' / 'model.json').write_text(json.dumps(manifest))
    startup = settings_from_parameters({'data_dir': str(data)})
    with pytest.raises(ModelError, match=r'^(DOF map|matrix file) must lie inside the data '
                                         rf'folder {re.escape(str(data))} \(data_dir\), got '):
        settings_from_parameters({**startup.values(), 'model': str(data / 'fe')}, startup,
                                 changed={'model'})
    # The same folder named at start-up (by the operator) loads.
    assert settings_from_parameters({'model': str(data / 'fe')}).model.mode_count > 0


def test_verify_compares_only_the_fields_a_log_has(truss, paper_psd, defaults):
    from types import SimpleNamespace

    from randvib_ros.commands.bag_log import compared_fields

    request = EvaluateComponent.Request(node_id=8, direction='x', hard_mounted_frequency=144.4,
                                        mass_ratio=0.001)
    recomputed = response_from_load(evaluate_component(truss, paper_psd,
                                                       *request_to_specs(request, defaults)))
    fields = list(recomputed.get_fields_and_field_types())
    assert compared_fields(recomputed, recomputed) == (fields, [])
    # A log recorded before the expected peak was part of the response.
    older = SimpleNamespace(**{name: getattr(recomputed, name) for name in fields
                               if name not in ('expected_peak_g', 'peak_duration_s')})
    assert compared_fields(recomputed, older) == (
        [n for n in fields if n not in ('expected_peak_g', 'peak_duration_s')],
        ['expected_peak_g', 'peak_duration_s'])
