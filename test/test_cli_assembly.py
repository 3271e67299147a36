"""`randvib evaluate --component ...`: several components at once, text, JSON, plot, refusals."""

import json
import subprocess
import sys

import numpy as np
import pytest

from randvib_ros.core.analysis import evaluate_assembly
from randvib_ros.core.placement import PlacementSpec
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.units import accel_to_g

RANDVIB = [sys.executable, '-m', 'randvib_ros.commands']
TWO = ['--component', 'node=8,direction=x,fc=144.4,mu=0.001',
       '--component', 'node=11,direction=x,fc=391.7,mass=0.7']


def run(*args):
    return subprocess.run([*RANDVIB, 'evaluate', *args], capture_output=True, text=True,
                          timeout=120)


def test_json_lists_the_components_in_order_with_their_values_alone(truss, paper_psd):
    result = run(*TWO, '--excitation', 'x', '--json')
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    expected = evaluate_assembly(truss, paper_psd, [
        (PlacementSpec(8, 'x', excitation='x'), ComponentSpec(144.4, mu=0.001)),
        (PlacementSpec(11, 'x', excitation='x'), ComponentSpec(391.7, component_mass=0.7))])
    assert [c['node_id'] for c in data['components']] == [8, 11]
    for got, load, alone in zip(data['components'], expected.components, expected.alone):
        assert got['sigma_g'] == pytest.approx(accel_to_g(load.sigma), rel=1e-12)
        assert got['alone_sigma_g'] == pytest.approx(accel_to_g(alone.sigma), rel=1e-12)
        assert got['interface_force_rms_n'] == pytest.approx(load.interface_force_rms,
                                                             rel=1e-12)
        for key in ('miles_sigma_g', 'interface_sigma_g', 'bare_sigma_g',
                    'component_psd_g2_per_hz', 'interface_psd_g2_per_hz'):
            assert key in got
        assert len(got['component_psd_g2_per_hz']) == len(got['frequency_hz'])
    assert data['components'][1]['component_mass_kg'] == 0.7
    assert len(data['coupled_frequencies_hz']) == 24 + 2
    assert data['inputs']['components'] == 2 and data['inputs']['excitation'] == 'x'


def test_text_has_a_row_per_component_with_the_change_from_alone():
    result = run('--component', 'node=8,fc=145,mu=0.01', '--component', 'node=7,fc=145,mu=0.01')
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.lstrip().startswith('# node'))
    rows = [line.split() for line in lines[header + 1:header + 3]]
    assert [row[:3] for row in rows] == [['1', '8', 'x'], ['2', '7', 'x']]
    assert [float(row[6]) for row in rows] == pytest.approx([27.80, 25.69], abs=0.005)
    assert [float(row[7]) for row in rows] == pytest.approx([34.69, 33.43], abs=0.005)
    assert [row[8] for row in rows] == ['-19.9', '-23.2']
    assert '2 components at once' in result.stdout


def test_plot_has_an_axes_per_component(tmp_path):
    path = tmp_path / 'two.png'
    result = run(*TWO, '--plot', str(path))
    assert result.returncode == 0, result.stderr
    from matplotlib.image import imread

    image = imread(path)
    assert image.shape[0] > image.shape[1]                # two axes stacked: taller than wide
    assert np.ptp(image[..., :3]) > 0.5


@pytest.mark.parametrize('args, message', [
    (['--component', 'node=8,fc=145'], "component must be 'node=N,direction=D,fc=F,mu=M'"),
    (['--component', 'node=8,fc=145,mu=0.01,mass=1'], 'component must be'),
    (['--component', 'node=8,fc=145,mu=0.01', '--component', 'node=7,direction=y,fc=9,mu=0.01'],
     'excitation must be the same for every component'),
    (['--component', 'node=8,fc=145,mu=0.01', '--node', '3'],
     'node must not be given with --component'),
    (['--component', 'node=8,direction=q,fc=145,mu=0.01'],
     "component direction must be one of x, y, z, got 'q'"),
    (['--component', 'node=8,fc=145,mu=2'], 'mu must be in (0, 1] [-], got 2'),
    (['--fc', '100', '--mu', '0.01'], 'node must be given (or components by --component)'),
])
def test_refusals_are_one_line_with_exit_2(args, message):
    result = run(*args)
    assert result.returncode == 2
    assert result.stderr.count('\n') == 1 and message in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr


def run_sweep(*args):
    return subprocess.run([*RANDVIB, 'sweep', *args], capture_output=True, text=True,
                          timeout=120)


def test_sweep_varies_one_component_while_the_others_stay(truss, paper_psd):
    from randvib_ros.core.sweep import sweep_component

    result = run_sweep('--component', 'node=8', '--component', 'node=7,fc=145,mu=0.01',
                       '--vary', '1', '--fc', '100,145,200', '--mu', '0.001,0.01', '--json')
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    expected = sweep_component(truss, paper_psd, PlacementSpec(8, 'x'), fc_hz=[100, 145, 200],
                               mu=[0.001, 0.01], companions=[
                                   (PlacementSpec(7, 'x'), ComponentSpec(145.0, mu=0.01))])
    np.testing.assert_allclose(data['envelope_sigma_g'], accel_to_g(expected.envelope_sigma),
                               rtol=1e-12)
    assert data['inputs']['companions'] == [{'node_id': 7, 'direction': 'x', 'fc_hz': 145.0,
                                             'mu': 0.01}]
    text = run_sweep('--component', 'node=8', '--component', 'node=7,fc=145,mu=0.01',
                     '--vary', '1', '--fc', '100,145,200', '--mu', '0.01').stdout
    assert 'attached   node 7 x, mu 0.01, f_c 145 Hz (stays while the sweep runs)' in text


@pytest.mark.parametrize('args, message', [
    (['--component', 'node=8', '--fc', '100', '--mu', '0.01'],
     'vary must name the swept --component, 1 to 1, got None'),
    (['--component', 'node=8', '--component', 'node=7', '--vary', '1', '--fc', '100', '--mu',
      '0.01'], "component must be 'node=N,direction=D,fc=F,mu=M'"),
    (['--fc', '100', '--mu', '0.01', '--vary', '1'], 'node must be given'),
])
def test_sweep_refusals(args, message):
    result = run_sweep(*args)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert result.stderr.count('\n') == 1
