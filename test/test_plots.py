"""Figures: files written, axes labelled, the expected series drawn."""

import numpy as np
import pytest

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.design import (
    envelope_spec,
    mass_acceleration_curve,
    rank_mountings,
    tune_connection,
)
from randvib_ros.core.sweep import sweep_component
from randvib_ros.io import plots

PNG = b'\x89PNG\r\n\x1a\n'


def written(path):
    data = path.read_bytes()
    assert data.startswith(PNG) and len(data) > 10_000
    return True


def labels(ax):
    return [line.get_label() for line in ax.get_lines()]


def test_sweep_plot(truss, paper_psd, tmp_path):
    grid = sweep_component(truss, paper_psd, fc_hz=np.geomspace(20, 500, 40), mu=[1e-3, 1e-2],
                           node_id=8, direction='x')
    fig = plots.plot_sweep(grid, path=str(tmp_path / 'sweep.png'))
    ax, = fig.axes
    assert labels(ax) == ['mu = 0.001', 'mu = 0.01', 'Miles', 'envelope']
    assert ax.get_xscale() == 'log' and '[Hz]' in ax.get_xlabel() and '[g]' in ax.get_ylabel()
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), grid.sigma[0] / 9.80665)
    assert written(tmp_path / 'sweep.png')
    # Plain frequency labels at 1-2-5 steps, none on the minor ticks (they overlapped).
    low, high = ax.get_xlim()
    shown = [t.get_text() for t in ax.get_xticklabels() if low <= t.get_position()[0] <= high]
    assert shown == ['20', '50', '100', '200', '500']
    assert not any(t.get_text() for t in ax.get_xticklabels(minor=True))


def test_mass_acceleration_plot(truss, paper_psd, tmp_path):
    curve = mass_acceleration_curve(truss, paper_psd, mu=[1e-4, 1e-2], node_id=8,
                                    direction='x')
    fig = plots.plot_mass_acceleration(curve, path=str(tmp_path / 'mac.png'))
    assert labels(fig.axes[0])[:3] == ['coupled envelope', 'Miles (max over f_c)',
                                       'mu -> 0 limit (decoupled)']
    assert 'Sec. III.B asymptote (mode 3)' in labels(fig.axes[0])
    assert fig.axes[0].get_xlabel() == 'component mass [kg]'
    assert written(tmp_path / 'mac.png')


def test_psd_and_test_spec_plots(truss, paper_psd, tmp_path):
    load = evaluate_component(truss, paper_psd, node_id=8, direction='x',
                              hard_mounted_frequency_hz=144.4, mass_ratio=0.01)
    fig = plots.plot_psds(load, path=str(tmp_path / 'psd.png'))
    ax = fig.axes[0]
    assert labels(ax) == ['base input', 'mount, bare', 'mount, with component',
                          'component', 'f_c']
    assert ax.get_xscale() == 'log' and ax.get_yscale() == 'log'
    assert written(tmp_path / 'psd.png')
    spec = envelope_spec(load.freq_hz, load.interface_psd)
    fig = plots.plot_test_spec(load, spec, path=str(tmp_path / 'spec.png'))
    assert labels(fig.axes[0])[-1].startswith('test spec')
    assert written(tmp_path / 'spec.png')


@pytest.mark.parametrize('which', ['rank', 'tune'])
def test_rank_and_tune_plots(truss, paper_psd, tmp_path, which):
    path = tmp_path / f'{which}.png'
    if which == 'rank':
        rows = rank_mountings(truss, paper_psd, mu=0.01, fc_bounds_hz=(50, 300))
        fig = plots.plot_rank(rows, path=str(path))
        assert len(fig.axes[0].patches) == 24
    else:
        tuning = tune_connection(truss, paper_psd, fc_bounds_hz=(50, 300), mu=0.01, node_id=8,
                                 direction='x')
        fig = plots.plot_tuning(tuning, path=str(path))
        assert labels(fig.axes[0])[0] == 'sigma'
    assert written(path)
