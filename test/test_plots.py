"""Figures for a report: rendered files read back, titles, units, styles, nothing hidden."""

import itertools
import re

from matplotlib.colors import to_rgb
import matplotlib.image
import numpy as np
import pytest

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.damping import Damping
from randvib_ros.core.design import (
    derive_test_spec,
    mass_acceleration_curve,
    rank_mountings,
    tune_connection,
)
from randvib_ros.core.placement import PlacementSpec, resolve_placement
from randvib_ros.core.psd import preset_psd
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.sweep import sweep_component
from randvib_ros.io import plots
from randvib_ros.io.report import inputs_to_dict

PNG = b'\x89PNG\r\n\x1a\n'
G = 9.80665


def inputs(model, psd, placement=None, **extra):
    return inputs_to_dict(model, psd, psd_text='paper', psd_unit='g2',
                          damping=Damping.constant(0.05), method='modal', modes='all',
                          placement=placement, **extra)


def placement_of(model, psd, node=8, direction='x'):
    return resolve_placement(model, psd, PlacementSpec(node_id=node, direction=direction))


def rendered(path, size_in=plots.FIGURE_SIZE_IN):
    """The PNG at `path` read back as an RGB array, checked for its caption-ready size."""
    assert path.read_bytes().startswith(PNG)
    image = matplotlib.image.imread(path)[..., :3]
    width, height = size_in
    assert image.shape[:2] == (round(height * plots.DPI), round(width * plots.DPI))
    return image


def pixels_of(image, colour, tolerance=0.03) -> int:
    """How many pixels of the image have (nearly) this colour."""
    return int(np.sum(np.all(np.abs(image - np.asarray(to_rgb(colour))) < tolerance, axis=-1)))


def series(ax):
    """The labelled lines of the axes (legend entries), by label."""
    return {line.get_label(): line for line in ax.get_lines()
            if not line.get_label().startswith('_')}


def luminance(colour) -> float:
    r, g, b = to_rgb(colour)
    return 0.299 * r + 0.587 * g + 0.114 * b


def assert_distinct_in_greyscale(lines):
    """Every two series differ in dashes or marker, or clearly in grey level."""
    for a, b in itertools.combinations(lines, 2):
        style = (str(a.get_linestyle()), a.get_marker()) != (str(b.get_linestyle()),
                                                            b.get_marker())
        grey = abs(luminance(a.get_color()) - luminance(b.get_color())) > 0.15
        assert style or grey, (a.get_label(), b.get_label())


def assert_plain_ticks(axis):
    """Tick labels are plain numbers: no 1e-05 and no 10^n."""
    low, high = sorted(axis.get_view_interval())
    texts = [t.get_text() for t in axis.get_ticklabels()
             if low <= t.get_position()[axis.axis_name == 'y'] <= high and t.get_text()]
    assert texts and all(re.fullmatch(r'\d+(\.\d+)?', t) for t in texts), texts
    return texts


def assert_titled(fig, *words):
    title = fig.get_suptitle() + '\n' + fig.axes[0].get_title()
    for word in words:
        assert word in title, (word, title)
    return title


def assert_units(ax):
    assert re.search(r'\[.+\]', ax.get_xlabel()) and re.search(r'\[.+\]', ax.get_ylabel())


def assert_legend_outside(fig):
    """The legend sits below the axes (it hides no curve) and within the figure (none clipped)."""
    (legend,) = fig.legends
    fig.draw_without_rendering()                     # the constrained layout, as saved
    box, axes = legend.get_window_extent(), fig.axes[0].get_window_extent()
    assert box.y1 <= axes.y0
    page = fig.bbox
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0, (box, page)


@pytest.fixture(scope='module')
def sweep(truss, paper_psd):
    # A coarse grid: the refined envelope lies between its points.
    return sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                           fc_hz=np.geomspace(20, 500, 12), mu=[1e-3, 1e-2, 0.1])


def test_sweep_plot_puts_each_envelope_on_its_curve(truss, paper_psd, sweep, tmp_path):
    given = inputs(truss, paper_psd, placement_of(truss, paper_psd))
    fig = plots.plot_sweep(sweep, path=str(tmp_path / 'sweep.png'), inputs=given)
    ax = fig.axes[0]
    lines = series(ax)
    assert list(lines) == ['mu = 0.001', 'mu = 0.01', 'mu = 0.1', "Miles' equation (Eq. 1)",
                           'envelope (largest sigma)']
    assert_titled(fig, 'node 8 x', 'excitation x', 'paper Sec. III', 'modal method')
    assert ax.get_xscale() == 'log' and '[Hz]' in ax.get_xlabel() and '[g]' in ax.get_ylabel()
    assert assert_plain_ticks(ax.xaxis)[:3] == ['20', '30', '50']
    assert not any(t.get_text() for t in ax.get_xticklabels(minor=True))
    markers = lines['envelope (largest sigma)']
    for k, mu in enumerate(sweep.mu):
        curve = lines[f'mu = {mu:.3g}']
        x, y = curve.get_xdata(), curve.get_ydata()
        # The grid values, and the refined maximum as one more vertex of the curve.
        np.testing.assert_allclose(np.delete(y, np.flatnonzero(x == sweep.envelope_fc_hz[k])),
                                   sweep.sigma[k][np.argsort(sweep.fc_hz)] / G)
        assert (markers.get_xdata()[k], markers.get_ydata()[k]) in set(zip(x, y))
    assert_distinct_in_greyscale([lines[f'mu = {mu:.3g}'] for mu in sweep.mu])
    assert_legend_outside(fig)
    image = rendered(tmp_path / 'sweep.png')
    for line in [lines[f'mu = {mu:.3g}'] for mu in sweep.mu]:
        assert pixels_of(image, line.get_color()) > 500, line.get_label()


@pytest.mark.parametrize('suffix, magic', [('pdf', b'%PDF'), ('svg', b'<?xml')])
def test_the_file_format_follows_the_suffix(sweep, tmp_path, suffix, magic):
    path = tmp_path / f'sweep.{suffix}'
    plots.plot_sweep(sweep, 'node 8 x', path=str(path))
    assert path.read_bytes().startswith(magic)


def test_psd_plot_shows_the_bare_mount_under_the_coupled_one(truss, paper_psd, tmp_path):
    load = evaluate_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                              ComponentSpec(fc_hz=144.4, mu=0.01))
    given = inputs(truss, paper_psd, load.case.placement)
    fig = plots.plot_psds(load, path=str(tmp_path / 'psd.png'), inputs=given)
    ax = fig.axes[0]
    lines = series(ax)
    assert list(lines) == ['component', 'mount, with the component', 'mount, bare structure',
                           'base input', 'f_c = 144.4 Hz']
    assert_titled(fig, 'node 8 x', 'f_c = 144.4 Hz', 'excitation x', 'paper Sec. III',
                  'modal method', '34.66 g')
    assert ax.get_xscale() == 'log' and ax.get_yscale() == 'log'
    assert_units(ax)
    assert_plain_ticks(ax.xaxis)
    assert_plain_ticks(ax.yaxis)
    bare, coupled = lines['mount, bare structure'], lines['mount, with the component']
    assert bare.get_zorder() > coupled.get_zorder() and bare.get_linestyle() != '-'
    assert_distinct_in_greyscale(list(lines.values())[:4])
    image = rendered(tmp_path / 'psd.png')
    assert pixels_of(image, bare.get_color()) > 1000          # drawn over, not hidden
    assert pixels_of(image, coupled.get_color()) > 1000


def test_test_spec_plot(truss, tmp_path):
    gevs = preset_psd('gevs-qual')
    load = evaluate_component(truss, gevs, PlacementSpec(node_id=8, direction='x'),
                              ComponentSpec(fc_hz=144.4, mu=0.01))
    derived = derive_test_spec(load.freq_hz, load.interface_psd, 6)
    fig = plots.plot_test_spec(load, derived, path=str(tmp_path / 'spec.png'),
                               inputs=inputs(truss, gevs, load.case.placement))
    lines = series(fig.axes[0])
    spec = next(line for label, line in lines.items() if label.startswith('test spec'))
    np.testing.assert_allclose(spec.get_xdata(), derived.spec.freq_hz)
    assert 'floor: NASA-STD-7001A / GEVS minimum workmanship, 20-2000 Hz' in lines
    assert_titled(fig, 'GEVS component qualification', '+/-25 dB/oct', 'at most 6 breakpoints')
    image = rendered(tmp_path / 'spec.png')
    assert pixels_of(image, spec.get_color()) > 1000


@pytest.fixture(scope='module')
def curves(truss, paper_psd):
    return [mass_acceleration_curve(truss, paper_psd,
                                    PlacementSpec(node_id=8, direction=d, excitation=e),
                                    mu=[1e-5, 1e-3, 1e-1])
            for d, e in (('x', 'x'), ('x', 'y'))]


def test_mass_acceleration_plot_shows_the_limit_and_the_asymptote(truss, paper_psd, curves,
                                                                  tmp_path):
    curve = curves[0]
    given = inputs(truss, paper_psd, placement_of(truss, paper_psd),
                   fc_range_hz=curve.fc_bounds_hz)
    fig = plots.plot_mass_acceleration(curve, path=str(tmp_path / 'mac.png'),
                                       total_mass=truss.total_mass, inputs=given)
    ax = fig.axes[0]
    lines = series(ax)
    assert list(lines) == ['coupled envelope', 'mu -> 0 limit 61.52 g',
                           'Sec. III.B asymptote 61.70 g (mode 3)',
                           "Miles' estimate 86.15 g (largest over f_c)"]
    limit, asymptote = lines['mu -> 0 limit 61.52 g'], lines[
        'Sec. III.B asymptote 61.70 g (mode 3)']
    # 0.3 % apart: the limit wide and pale, the asymptote thin and dashed over it.
    assert limit.get_linewidth() > 3 * asymptote.get_linewidth()
    assert asymptote.get_linestyle() != '-'
    assert_titled(fig, 'node 8 x', 'excitation x', 'f_c searched over 1-500 Hz', 'modal method')
    assert ax.get_xlabel() == 'component mass m_c [kg]'
    assert_units(ax)
    assert assert_plain_ticks(ax.xaxis)[0] == '0.001'
    mu_axis = fig.axes[0].child_axes[0]
    assert 'mu' in mu_axis.get_xlabel() and '[-]' in mu_axis.get_xlabel()
    assert assert_plain_ticks(mu_axis.xaxis)[:2] == ['0.00001', '0.0001']
    top = ax.get_ylim()[1]
    assert all(max(line.get_ydata()) < 0.95 * top for line in lines.values())  # none clipped
    assert_legend_outside(fig)
    rendered(tmp_path / 'mac.png')


def test_several_cases_overlay_as_in_fig_10(truss, curves, tmp_path):
    labels = ['case A: node 8 x, excitation x', 'case C: node 8 x, excitation y']
    fig = plots.plot_mass_acceleration(curves, path=str(tmp_path / 'fig10.png'), labels=labels,
                                       total_mass=truss.total_mass)
    ax = fig.axes[0]
    lines = series(ax)
    assert labels[0] in lines and labels[1] in lines
    assert lines[labels[0]].get_color() != lines[labels[1]].get_color()
    assert_distinct_in_greyscale([lines[label] for label in labels])
    # Each curve's own reference lines, in its colour; one legend entry per kind of line.
    drawn = [line for line in ax.get_lines() if line.get_label().startswith('_')]
    for label in labels:
        colour = lines[label].get_color()
        assert sum(line.get_color() == colour for line in drawn) >= 2
    assert sum(label.startswith('mu -> 0 limit') for label in lines) == 1
    assert_legend_outside(fig)
    top = ax.get_ylim()[1]
    assert all(max(line.get_ydata(), default=0) < 0.95 * top for line in ax.get_lines())
    image = rendered(tmp_path / 'fig10.png')
    for label in labels:
        assert pixels_of(image, lines[label].get_color()) > 500


def test_rank_plot_labels_are_readable(truss, paper_psd, tmp_path):
    rows = rank_mountings(truss, paper_psd, mu=0.01, fc_bounds_hz=(50, 300))
    given = inputs(truss, paper_psd, fc_range_hz=(50, 300))
    fig = plots.plot_rank(rows, path=str(tmp_path / 'rank.png'), title='m_c = 0.7151 kg '
                          '(mu = 0.01)', inputs=given)
    ax = fig.axes[0]
    assert len(ax.patches) == 24
    labels = ax.get_yticklabels()
    top = max(labels, key=lambda t: t.get_position()[1])
    assert top.get_text() == 'node 8 x (excitation x)'                # worst on top
    assert all(t.get_rotation() == 0 and t.get_fontsize() >= 8 for t in labels)
    assert_titled(fig, 'mu = 0.01', 'f_c searched over 50-300 Hz', 'paper Sec. III')
    assert '[g]' in ax.get_xlabel()
    size = fig.get_size_inches()
    rendered(tmp_path / 'rank.png', size_in=tuple(size))


def test_tune_plot_has_a_legend_for_the_allowable_and_the_band(truss, paper_psd, tmp_path):
    tuning = tune_connection(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                             fc_bounds_hz=(60, 400), mu=0.01)
    given = inputs(truss, paper_psd, placement_of(truss, paper_psd), fc_range_hz=(60, 400))
    fig = plots.plot_tuning(tuning, path=str(tmp_path / 'tune.png'), inputs=given)
    ax = fig.axes[0]
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[0] == 'component sigma'
    assert any(t.startswith('allowable 17.34 g') for t in legend)
    assert 'f_c to avoid (sigma above the allowable)' in legend
    assert any(t.startswith('best f_c: 60.0 Hz') and 'lower bound' in t for t in legend)
    assert_titled(fig, 'node 8 x', 'm_c = 0.7151 kg', 'modal method')
    ticks = assert_plain_ticks(ax.xaxis)
    assert ticks[0] == '60' and ticks[-1] == '400' and len(ticks) >= 6
    stiffness = ax.child_axes[0]
    assert '[kN/m]' in stiffness.get_xlabel()
    assert len(assert_plain_ticks(stiffness.xaxis)) >= 3
    image = rendered(tmp_path / 'tune.png')
    assert pixels_of(image, '#000000') > 1000
