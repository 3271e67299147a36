"""`randvib model export|info` and `randvib modes|evaluate --model FILE`."""

import json

from conftest import OP2_FIXTURE
import numpy as np
import pytest

from randvib_ros.commands.main import main
from randvib_ros.io import fe_files
from randvib_ros.io.models import DEFAULT_MODEL, load_fe_model

pytestmark = pytest.mark.usefixtures('private_model_cache')


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_export_op2_then_info_and_evaluate_from_the_file(tmp_path, capsys):
    out = tmp_path / 'rod.npz'
    written = _json(capsys, ['model', 'export', OP2_FIXTURE, '-o', str(out), '--json'])
    assert written['mode_count'] == 3 and written['dof_count'] == 15
    info = _json(capsys, ['model', 'info', str(out), '--json'])
    assert info['source_units']['system'] == 'MN-MM'
    assert info['provenance']['exported_from'] == OP2_FIXTURE
    assert info['modes'][2]['effective_mass_kg']['x'] == pytest.approx(5.0563027, rel=1e-7)
    assert info['completeness']['captured_percent'][0] == pytest.approx(
        100 * 5.0563027 / 5.0766517, rel=1e-6)
    direct = _json(capsys, ['evaluate', '--model', OP2_FIXTURE, '--node', '3', '--direction',
                            'x', '--fc', '900', '--mass', '0.5', '--psd', 'gevs-qual', '--json'])
    from_file = _json(capsys, ['evaluate', '--model', str(out), '--node', '3', '--direction',
                               'x', '--fc', '900', '--mass', '0.5', '--psd', 'gevs-qual',
                               '--json'])
    assert from_file['sigma_g'] == direct['sigma_g']
    assert 10 < direct['sigma_g'] < 200


def test_info_prints_table_1_of_an_fe_folder(tmp_path, capsys):
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), tmp_path / 'fe', 'mtx')
    assert main(['model', 'info', str(tmp_path / 'fe')]) == 0
    text = capsys.readouterr().out
    assert 'source units: N-M' in text and 'method: dense eigh, cutoff 750 Hz' in text
    # Percentages of the total mass, as the table's: 4.6 of 71.5 kg sit on the supports.
    assert ('effective mass of the modes (the sums of the table): x 91.8 %, y 93.4 % of the '
            'total mass\n  the most fixed-base modes can carry (the mass on free DOFs): '
            'x 93.6 %, y 93.6 %\n') in text
    assert '   3          144.46       77.39        0.63' in text


def test_export_options_and_modes_from_the_file(tmp_path, capsys):
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), tmp_path / 'fe', 'npz')
    out = tmp_path / 'exported.npz'
    assert main(['model', 'export', str(tmp_path / 'fe'), '-o', str(out), '--cutoff', 'inf',
                 '--nodes', '8,11']) == 0
    assert 'wrote' in capsys.readouterr().out
    data = _json(capsys, ['modes', '--model', str(out), '--json'])
    reference = _json(capsys, ['modes', '--json'])
    assert len(data['modes']) == 24
    np.testing.assert_allclose([m['frequency_hz'] for m in data['modes']],
                               [m['frequency_hz'] for m in reference['modes']], rtol=1e-9)


def test_builtin_sources_take_no_extraction_options(capsys):
    assert main(['model', 'info', DEFAULT_MODEL, '--cutoff', '100']) == 2
    assert 'apply to file sources' in capsys.readouterr().err
