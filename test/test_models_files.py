"""Native modal files and FE-matrix folders: round trips, the paper truss to 1e-9, the cache."""

import argparse
import dataclasses
import json
import os
import time

from conftest import OP2_FIXTURE
import numpy as np
import pytest
from specs import specs

from randvib_ros.commands import main as command_line
from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.psd import preset_psd
from randvib_ros.io import fe_files, modal_file, models
from randvib_ros.io.models import DEFAULT_CUTOFF_HZ, DEFAULT_MODEL, load_fe_model, load_model
from randvib_ros.messages.settings import settings_from_parameters
from randvib_ros.validation import TABLE_1

CASE = dict(node_id=8, direction='x', fc_hz=144.4, mu=0.001)
REL = 1e-9


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(models.CACHE_ENV, str(tmp_path / 'cache'))
    load_model.cache_clear()
    yield
    load_model.cache_clear()


@pytest.fixture(scope='module')
def builtin():
    return load_model(DEFAULT_MODEL)


@pytest.fixture(scope='module')
def psd():
    return preset_psd('paper')


def _sigma(model, psd, modes='all'):
    return evaluate_component(model, psd, *specs(modes=modes, **CASE)).sigma


def test_default_cutoff_is_1_5_times_the_paper_psd_band():
    assert DEFAULT_CUTOFF_HZ == 750.0


def test_native_round_trip_is_exact(tmp_path, builtin):
    path = tmp_path / 'truss.npz'
    digest = modal_file.write_modal_file(builtin, path)
    back = load_model(str(path))
    for field in ('frequencies_hz', 'shapes', 'dof_node_ids', 'dof_axes', 'participation',
                  'rigid_body_mass'):
        np.testing.assert_array_equal(getattr(back, field), getattr(builtin, field))
    assert back.name == builtin.name and back.source == str(path)
    header = modal_file.read_modal_header(path)
    assert header['format'] == 'randvib-modal' and header['version'] == 1
    assert header['content_sha256'] == digest == back.provenance['content_sha256']
    assert header['units']['shapes'] == 'kg^-1/2'
    assert header['total_mass_kg'] == pytest.approx(71.51, abs=0.005)
    assert 'unit base translation' in header['participation_convention']
    assert header['source_units']['system'] == 'N-M'
    assert header['damping'] is None


def test_native_file_keeps_damping_and_provenance(tmp_path, builtin):
    import dataclasses

    damped = dataclasses.replace(builtin, damping_ratio=np.full(builtin.mode_count, 0.02),
                                 provenance={'method': 'test'})
    modal_file.write_modal_file(damped, tmp_path / 'd.npz', damping_note='test assumption')
    back = modal_file.read_modal_file(tmp_path / 'd.npz')
    np.testing.assert_array_equal(back.damping_ratio, damped.damping_ratio)
    assert back.provenance['method'] == 'test'
    assert back.provenance['damping'] == 'test assumption'


@pytest.mark.parametrize('fmt', ['mtx', 'npz'])
def test_paper_truss_through_fe_matrices_all_modes(tmp_path, builtin, psd, fmt):
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), tmp_path / fmt, fmt)
    model = load_model(str(tmp_path / fmt) + '?cutoff_hz=inf')
    assert model.mode_count == builtin.mode_count == 24
    np.testing.assert_allclose(model.frequencies_hz, builtin.frequencies_hz, rtol=REL)
    np.testing.assert_allclose(model.effective_mass, builtin.effective_mass, rtol=REL,
                               atol=REL * builtin.total_mass)
    assert model.total_mass == pytest.approx(builtin.total_mass, rel=REL)
    assert _sigma(model, psd) == pytest.approx(_sigma(builtin, psd), rel=REL)


@pytest.mark.parametrize('fmt', ['mtx', 'npz'])
def test_paper_truss_through_fe_matrices_default_cutoff(tmp_path, builtin, psd, fmt):
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), tmp_path / fmt, fmt)
    model = load_model(str(tmp_path / fmt / 'model.json'))
    assert model.frequencies_hz.max() <= 750.0 < builtin.frequencies_hz[model.mode_count]
    for mode, freq, pct_x, pct_y in TABLE_1:                 # Table 1: modes below 500 Hz
        percent = 100 * model.effective_mass[mode - 1] / model.total_mass
        reference = 100 * builtin.effective_mass[mode - 1] / builtin.total_mass
        assert model.frequencies_hz[mode - 1] == pytest.approx(
            builtin.frequencies_hz[mode - 1], rel=REL)
        np.testing.assert_allclose(percent[:2], reference[:2], rtol=REL, atol=1e-9)
        assert model.frequencies_hz[mode - 1] == pytest.approx(freq, rel=1e-3)
        assert percent[0] == pytest.approx(pct_x, abs=0.05)
        assert percent[1] == pytest.approx(pct_y, abs=0.05)
    # the paper's 1 % rule picks the same modes from either model, and the same sigma
    assert _sigma(model, psd, 'auto') == pytest.approx(_sigma(builtin, psd, 'auto'), rel=REL)
    assert model.provenance['method'] == 'dense eigh'
    assert model.provenance['cutoff_hz'] == 750.0


def test_fe_units_are_converted_to_si(tmp_path, builtin):
    folder = tmp_path / 'nmm'
    fe = load_fe_model(DEFAULT_MODEL)
    fe_files.write_fe_model(fe, folder, 'npz')
    import scipy.sparse as sp

    sp.save_npz(folder / 'K.npz', (fe.stiffness / 1000).tocsr())       # N/mm
    sp.save_npz(folder / 'M.npz', (fe.mass / 1000).tocsr())            # t
    manifest = json.loads((folder / 'model.json').read_text())
    manifest['units'] = {'force': 'N', 'length': 'mm'}
    (folder / 'model.json').write_text(json.dumps(manifest))
    model = load_model(str(folder), cutoff_hz=float('inf'))
    np.testing.assert_allclose(model.frequencies_hz, builtin.frequencies_hz, rtol=REL)
    np.testing.assert_allclose(np.abs(model.shapes), np.abs(builtin.shapes), rtol=1e-8,
                               atol=1e-12)
    assert model.total_mass == pytest.approx(builtin.total_mass, rel=REL)
    assert model.provenance['source_units']['mass_unit_kg'] == 1000.0


def test_cache_makes_the_second_start_read_only(tmp_path, monkeypatch):
    folder = tmp_path / 'fe'
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), folder, 'mtx')
    first = load_model(str(folder))
    cached = models.cache_path(str(folder), {'cutoff_hz': DEFAULT_CUTOFF_HZ})
    assert os.path.isfile(cached)
    assert modal_file.read_modal_header(cached)['provenance']['cache_of'] == str(folder)
    load_model.cache_clear()

    def no_extraction(*args, **kwargs):
        raise AssertionError('extraction ran although the cache is valid')

    monkeypatch.setattr(models, 'extract_modes', no_extraction)
    second = load_model(str(folder))
    np.testing.assert_array_equal(second.shapes, first.shapes)
    assert second.provenance['input_sha256'] == first.provenance['input_sha256']
    # a changed input file is a new cache key: extraction runs again
    load_model.cache_clear()
    stamp = time.time() + 10
    os.utime(folder / 'K.mtx', (stamp, stamp))
    with pytest.raises(AssertionError, match='extraction ran'):
        load_model(str(folder))


def test_damaged_cache_is_rebuilt_with_a_warning(tmp_path):
    folder = tmp_path / 'fe'
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), folder, 'npz')
    load_model(str(folder))
    cached = models.cache_path(str(folder), {'cutoff_hz': DEFAULT_CUTOFF_HZ})
    with open(cached, 'r+b') as stream:
        stream.truncate(os.path.getsize(cached) // 2)
    load_model.cache_clear()
    with pytest.warns(UserWarning, match='cached modal file ignored and rebuilt'):
        model = load_model(str(folder))
    assert model.mode_count == 12
    assert modal_file.read_modal_file(cached).mode_count == 12


def test_nodes_option_keeps_only_those_rows(tmp_path, builtin):
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), tmp_path / 'fe', 'npz')
    with pytest.warns(UserWarning, match=r'5 modes up to 750 Hz carry too little .* '
                      r'x 80\.3 % of the total mass'):
        model = load_model(str(tmp_path / 'fe') + '?nodes=8,11&max_modes=5&cache=0')
    assert sorted(set(model.dof_node_ids.tolist())) == [8, 11]
    assert model.mode_count == 5
    np.testing.assert_allclose(model.participation, builtin.participation[:5], rtol=REL,
                               atol=1e-12)


def test_cutoff_follows_the_psd_when_the_caller_passes_it(tmp_path):
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), tmp_path / 'fe', 'npz')
    gevs = preset_psd('gevs-qual')
    cutoff = models.cutoff_for_psd(gevs)
    assert cutoff == 3000.0
    assert load_model(str(tmp_path / 'fe'), cutoff_hz=cutoff).mode_count == 24
    # the same keyword is ignored where no modes are computed
    assert load_model(OP2_FIXTURE, cutoff_hz=cutoff).mode_count == 3
    assert load_model(DEFAULT_MODEL, cutoff_hz=cutoff).mode_count == 24


def test_callers_that_know_their_psd_solve_up_to_its_cutoff(tmp_path):
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), tmp_path / 'fe', 'npz')
    source = str(tmp_path / 'fe')
    cutoff = models.cutoff_for_psd(preset_psd('gevs-qual'))            # 3000 Hz
    assert load_model(source, default_cutoff_hz=cutoff).mode_count == 24
    assert load_model(source).mode_count == 12                         # 750 Hz
    # a cutoff written in the source wins over the caller's default
    assert load_model(source + '?cutoff_hz=400', default_cutoff_hz=cutoff).mode_count == 7
    # the node's settings and the command line both pass their PSD's cutoff
    settings = settings_from_parameters({'model': source, 'psd': 'gevs-qual'})
    assert settings.model.mode_count == 24
    assert settings_from_parameters({'model': source}).model.mode_count == 12
    model, _ = command_line._model_and_psd(argparse.Namespace(model=source, psd='gevs-qual',
                                                     psd_unit='g2'))
    assert model.mode_count == 24
    # where no modes are computed the caller's PSD changes nothing: the same model, not a reload
    for other in (OP2_FIXTURE, DEFAULT_MODEL):
        assert load_model(other, default_cutoff_hz=cutoff) is load_model(other)


def test_a_file_changed_on_disk_is_read_again(tmp_path, builtin, psd):
    # The cache was keyed by path: after the file changed, the node served the old model
    # while the command line read the new one. It is keyed on the files' identity now.
    path = str(tmp_path / 'structure.npz')
    modal_file.write_modal_file(builtin, path)
    first = load_model(path)
    assert load_model(path) is first                           # unchanged: not read again
    stiffer = dataclasses.replace(builtin, frequencies_hz=builtin.frequencies_hz * 1.1)
    modal_file.write_modal_file(stiffer, path)
    second = load_model(path)
    assert second is not first
    np.testing.assert_array_equal(second.frequencies_hz, stiffer.frequencies_hz)
    assert modal_file.model_hash(second) != modal_file.model_hash(first)
    assert _sigma(second, psd) != _sigma(first, psd)
    # The same bytes written again (a new inode and mtime) are read again, same numbers.
    modal_file.write_modal_file(stiffer, path)
    third = load_model(path)
    assert third is not second and modal_file.model_hash(third) == modal_file.model_hash(second)


def test_an_fe_folder_changed_on_disk_is_solved_again(tmp_path, builtin):
    folder = tmp_path / 'fe'
    fe = load_fe_model(DEFAULT_MODEL)
    fe_files.write_fe_model(fe, folder, 'npz')
    first = load_model(str(folder), cutoff_hz=float('inf'))
    fe_files.write_fe_model(dataclasses.replace(fe, stiffness=fe.stiffness * 4.0), folder, 'npz')
    second = load_model(str(folder), cutoff_hz=float('inf'))
    np.testing.assert_allclose(second.frequencies_hz, 2 * first.frequencies_hz, rtol=1e-9)
    assert load_fe_model(str(folder)).stiffness.sum() == pytest.approx(4 * fe.stiffness.sum())
