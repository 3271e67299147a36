"""
Figures for a report, as the paper draws them (Figs. 4-10), headless (matplotlib's Agg).

Each function returns the Figure it drew and writes it when given a path; the file format
follows the path's suffix (.png, .pdf, .svg). Figures are made without pyplot, so no display
is ever needed. Every figure has a title stating what was computed (node, direction,
excitation, PSD, method), units on both axes, tick labels in plain numbers, and series told
apart by line style and marker as well as colour, so that a greyscale print keeps them apart.
An `inputs` dictionary (`randvib_ros.io.report.inputs_to_dict`) gives the title's details.
"""

from __future__ import annotations

from collections.abc import Sequence
import contextlib
import math

import matplotlib
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
import numpy as np

from randvib_ros.core.analysis import AssemblyLoad, ComponentLoad
from randvib_ros.core.design import DerivedSpec, MassAccelerationCurve, MountingRank, Tuning
from randvib_ros.core.sweep import SweepGrid
from randvib_ros.core.units import DIRECTIONS, accel_psd_to_g2, accel_to_g
from randvib_ros.io.report import number_ranges

FIGURE_SIZE_IN = (6.3, 4.8)
"""Default figure size [in]: a report's text width (16 cm), legible at 9 pt once printed."""

DPI = 200
"""Resolution of raster files [1/in] (a 1260 x 960 pixel PNG by default)."""

FONT_SIZE_PT = 9.0
"""Body text of the figures [pt]: axis labels and ticks; titles a point larger."""

SERIES_STYLES = (
    dict(color='#000000', ls='-', marker='o'),
    dict(color='#0072B2', ls='--', marker='s'),
    dict(color='#D55E00', ls='-.', marker='^'),
    dict(color='#E69F00', ls=':', marker='v'),
    dict(color='#009E73', ls=(0, (6, 1.5, 1, 1.5, 1, 1.5)), marker='D'),
    dict(color='#CC79A7', ls=(0, (1, 1)), marker='P'),
    dict(color='#56B4E9', ls=(0, (8, 2)), marker='X'),
)
"""Styles of the data series, in order: the Okabe-Ito colours (safe for colour-blind
readers), each with its own dash pattern and marker for greyscale prints."""

REFERENCE_GREY = '#6e6e6e'
"""Colour of reference lines (Miles, allowables, floors), told apart by their dashes."""

LIMIT_STYLE = dict(lw=4.0, alpha=0.3, solid_capstyle='butt')
ASYMPTOTE_STYLE = dict(lw=0.9, ls=(0, (5, 2, 1, 2)))
MILES_STYLE = dict(ls='--', lw=1.2)
"""Lines of the mass-acceleration curve: the mu -> 0 limit wide and pale, the Sec. III.B
asymptote thin over it (the two lie within a percent of each other), Miles dashed."""


@contextlib.contextmanager
def _report_style():
    """The matplotlib settings of every figure here: fonts, lines, grid, resolution."""
    with matplotlib.rc_context({
        'font.size': FONT_SIZE_PT, 'axes.titlesize': FONT_SIZE_PT, 'axes.labelsize': FONT_SIZE_PT,
        'xtick.labelsize': FONT_SIZE_PT - 0.5, 'ytick.labelsize': FONT_SIZE_PT - 0.5,
        'legend.fontsize': FONT_SIZE_PT - 1, 'figure.titlesize': FONT_SIZE_PT + 1,
        'lines.linewidth': 1.4, 'lines.markersize': 4.5, 'axes.grid': True,
        'grid.alpha': 0.35, 'grid.linewidth': 0.6, 'savefig.dpi': DPI,
    }):
        yield


def _style(k: int) -> dict:
    return SERIES_STYLES[k % len(SERIES_STYLES)]


def _new_figure(size=FIGURE_SIZE_IN) -> tuple[Figure, object]:
    fig = Figure(figsize=size, layout='constrained')
    return fig, fig.add_subplot()


def _finish(fig: Figure, path: str | None) -> Figure:
    if path:
        fig.savefig(path, dpi=DPI)                 # the format follows the path's suffix
    return fig


def _plain_tick(value: float, _position=None) -> str:
    """A tick label in plain decimals: 0.0001, 2, 500 (never 1e-04 or 10^2)."""
    if value == 0 or not math.isfinite(value):
        return '0'
    return np.format_float_positional(float(value), precision=6, unique=True, trim='-')


def _log_axis(axis, low: float, high: float, scale: bool = True) -> None:
    """
    A log axis over [low, high] labelled in plain numbers, denser on short spans.

    `axis` is an Axes' xaxis or yaxis, set to a log scale here unless `scale` is False (a
    secondary axis, whose scale follows its functions).
    """
    if scale:
        getattr(axis.axes, f'set_{axis.axis_name}scale')('log')
    decades = math.log10(high / low) if high > low > 0 else 3.0
    if decades > 3.2:
        subs = (1.0,)
    elif decades > 1.6:
        subs = (1.0, 2.0, 5.0)
    elif decades > 1.0:
        subs = (1.0, 2.0, 3.0, 5.0, 7.0)
    else:
        subs = tuple(np.arange(1.0, 10.0))
    axis.set_major_locator(LogLocator(subs=subs, numticks=40))
    axis.set_major_formatter(FuncFormatter(_plain_tick))
    axis.set_minor_formatter(NullFormatter())


def _title(fig: Figure, ax, headline: str, details: Sequence[str]) -> None:
    """A headline (the figure's title) and lines of inputs (the axes' title)."""
    fig.suptitle(headline, fontweight='bold')
    ax.set_title('\n'.join(d for d in details if d), fontsize=FONT_SIZE_PT - 1)


def _input_lines(inputs: dict | None, placement: str = '') -> list[str]:
    """Title lines: placement and excitation, then PSD, method, damping and modes."""
    if not inputs:
        return [placement]
    if not placement and 'node_id' in inputs:
        placement = f'node {inputs["node_id"]} {inputs["direction"]}'
    excitation = f'excitation {inputs["excitation"]}' if inputs.get('excitation') else ''
    damping = inputs['damping']
    zeta = (f'zeta {damping["ratio"]:g}' if 'ratio' in damping and 'frequency_hz' not in damping
            else 'zeta from a table')
    modes = inputs['modes']
    mode_text = (f'modes {number_ranges(modes["used"])}' if 'used' in modes
                 else f'modes {modes["given"]}')
    searched = ('f_c searched over {:g}-{:g} Hz'.format(*inputs['fc_range_hz'])
                if 'fc_range_hz' in inputs else '')
    return [', '.join(p for p in (placement, excitation, searched) if p),
            f'PSD {inputs["psd"]["name"]}; {inputs["method"]} method, {zeta}, {mode_text}']


LEGEND_COLUMN_CHARS = 44
"""Longest label two legend columns hold side by side within the figure's width."""


def _legend(fig: Figure, columns: int = 2) -> None:
    """The legend below the axes, where it hides no curve, in one column if a label is long."""
    labels = [label for ax in fig.axes for label in ax.get_legend_handles_labels()[1]]
    if max(map(len, labels), default=0) > LEGEND_COLUMN_CHARS:
        columns = 1
    fig.legend(loc='outside lower center', ncols=columns, frameon=False)


def plot_sweep(grid: SweepGrid, title: str = '', path: str | None = None, *,
               inputs: dict | None = None) -> Figure:
    """
    Plot sigma [g] against f_c [Hz] for each mu, Miles dashed, each envelope marked (Figs. 4-9).

    Each curve passes through its refined envelope point (located between grid points), so
    the marker sits on the curve however coarse the grid.
    """
    with _report_style():
        fig, ax = _new_figure()
        order = np.argsort(grid.fc_hz)
        fc = grid.fc_hz[order]
        for k, (mu, row, env_fc, env) in enumerate(zip(grid.mu, accel_to_g(grid.sigma),
                                                       grid.envelope_fc_hz,
                                                       accel_to_g(grid.envelope_sigma))):
            at = np.searchsorted(fc, env_fc)
            x, y = np.insert(fc, at, env_fc), np.insert(row[order], at, env)
            ax.plot(x, y, markevery=0.1, label=f'mu = {mu:.3g}', **_style(k))
        ax.plot(fc, accel_to_g(grid.miles_sigma[0])[order], color=REFERENCE_GREY,
                ls=(0, (7, 3)), lw=1.2, label="Miles' equation (Eq. 1)")
        ax.plot(grid.envelope_fc_hz, accel_to_g(grid.envelope_sigma), ls='none', marker='*',
                ms=10, color='#000000', mfc='#ffffff', mew=1.2, zorder=5,
                label='envelope (largest sigma)')
        _log_axis(ax.xaxis, fc[0], fc[-1])
        ax.set_xlim(fc[0], fc[-1])
        ax.set_ylim(bottom=0)
        ax.set_xlabel('hard-mounted frequency f_c [Hz]')
        ax.set_ylabel('RMS component acceleration sigma [g]')
        placement = title or ''
        _title(fig, ax, 'Component acceleration against hard-mounted frequency',
               _input_lines(inputs, placement) if inputs else [
                   placement or f'{grid.method} method'])
        _legend(fig)
        return _finish(fig, path)


def plot_mass_acceleration(curves, title: str = '', path: str | None = None, *,
                           labels: Sequence[str] | None = None, total_mass: float | None = None,
                           inputs: dict | None = None) -> Figure:
    """
    Envelope [g] against mass [kg] (mu on the top axis) with Miles and the mu -> 0 limit.

    Parameters
    ----------
    curves : MassAccelerationCurve or sequence of them
        One curve per placement, overlaid as the paper's Fig. 10 does.
    title : str
        Placement line of the title when `inputs` does not give one.
    path : str, optional
        File to write (.png, .pdf or .svg).
    labels : sequence of str, optional
        One legend label per curve (e.g. 'case A: node 8 x, excitation x').
    total_mass : float, optional
        Structure mass [kg], for the mu axis (default: from the first curve).
    inputs : dict, optional
        The inputs in force, for the title.

    """
    if isinstance(curves, MassAccelerationCurve):
        curves = [curves]
    labels = list(labels) if labels else ['coupled envelope'] * len(curves)
    single = len(curves) == 1
    with _report_style():
        fig, ax = _new_figure()
        tops = []
        for k, (curve, label) in enumerate(zip(curves, labels)):
            colour = _style(k)['color']
            sigma = accel_to_g(curve.sigma)
            ax.plot(curve.component_mass, sigma, label=label, **_style(k))
            limit = float(accel_to_g(curve.limit_sigma))
            # Drawn wide and pale under the asymptote's thin line: both stay visible.
            ax.axhline(limit, color=colour, **LIMIT_STYLE,
                       label=f'mu -> 0 limit {limit:.2f} g' if single else None)
            tops += [limit, float(np.max(sigma))]
            if curve.asymptote is not None:
                value = float(accel_to_g(curve.asymptote.component_rms))
                ax.axhline(value, color=colour, **ASYMPTOTE_STYLE,
                           label=f'Sec. III.B asymptote {value:.2f} g (mode '
                                 f'{curve.asymptote.mode_number})' if single else None)
                tops.append(value)
            if curve.miles_applies:
                miles = float(accel_to_g(curve.miles_sigma))
                ax.axhline(miles, color=REFERENCE_GREY if single else colour, **MILES_STYLE,
                           label=f"Miles' estimate {miles:.2f} g (largest over f_c)"
                           if single else None)
                tops.append(miles)
        if not single:                 # one legend entry per kind of line, in grey
            for style, label in ((LIMIT_STYLE, 'mu -> 0 limit (pale band)'),
                                 (ASYMPTOTE_STYLE, 'Sec. III.B asymptote'),
                                 (MILES_STYLE, "Miles' estimate (largest over f_c)")):
                ax.plot([], [], color=REFERENCE_GREY, label=f'{label}, in its case colour',
                        **style)
        masses = np.concatenate([c.component_mass for c in curves])
        _log_axis(ax.xaxis, masses.min(), masses.max())
        ax.set_ylim(0, 1.1 * max(tops))
        ax.set_xlabel('component mass m_c [kg]')
        ax.set_ylabel('largest RMS acceleration over f_c [g]')
        structure = total_mass or float(curves[0].component_mass[0] / curves[0].mu[0])
        top = ax.secondary_xaxis('top', functions=(lambda m: m / structure,
                                                   lambda mu: mu * structure))
        top.set_xlabel('mass ratio mu = m_c / structure mass [-]')
        _log_axis(top.xaxis, masses.min() / structure, masses.max() / structure, scale=False)
        lo, hi = curves[0].fc_bounds_hz
        details = _input_lines(inputs, title) if inputs else [title, '']
        if not single or not inputs:               # each case names its own placement
            details[0] = f'f_c searched over {lo:g}-{hi:g} Hz' + (
                f', {title}' if title and single else '')
        _title(fig, ax, 'Mass-acceleration curve', details)
        _legend(fig)
        return _finish(fig, path)


def plot_psds(load: ComponentLoad, path: str | None = None, *,
              inputs: dict | None = None) -> Figure:
    """Input, bare mount, coupled mount (the interface) and component PSDs [g^2/Hz], log-log."""
    with _report_style():
        fig, ax = _new_figure()
        _draw_psds(ax, load)
        case = load.case
        _psd_axes(ax, load)
        _title(fig, ax, f'Acceleration PSDs: component sigma {accel_to_g(load.sigma):.2f} g, '
               f'mount {accel_to_g(load.interface_sigma):.2f} g',
               _input_lines(inputs, _case_line(load)) if inputs else [
                   _case_line(load), f'{case.method} method'])
        _legend(fig)
        return _finish(fig, path)


def _case_line(load: ComponentLoad) -> str:
    case = load.case
    return (f'node {case.node_id} {DIRECTIONS[case.axis]}, m_c = {case.component_mass:.4g} kg '
            f'(mu = {case.mu:.3g}), f_c = {case.fc_hz:g} Hz')


def _draw_psds(ax, load: ComponentLoad) -> None:
    f = load.freq_hz
    series = ((load.component_psd, 'component', dict(color='#000000', ls='-', lw=1.6)),
              (load.interface_psd, 'mount, with the component',
               dict(color='#D55E00', ls='-', lw=1.4)),
              # Over the coupled curve and dashed: where they agree both stay visible.
              (load.bare_psd, 'mount, bare structure',
               dict(color='#0072B2', ls=(0, (4, 2)), lw=1.4, zorder=3)),
              (load.input_psd, 'base input', dict(color=REFERENCE_GREY, ls=':', lw=1.4)))
    for values, label, style in series:
        ax.plot(f, np.maximum(accel_psd_to_g2(values), 1e-30), label=label, **style)
    ax.axvline(load.case.fc_hz, color='#000000', lw=0.8, ls=(0, (1, 3)),
               label=f'f_c = {load.case.fc_hz:g} Hz')


def _psd_axes(ax, load: ComponentLoad, extra=()) -> None:
    """Log-log axes over the band, the levels shown down to 1e-6 of the highest."""
    f = load.freq_hz
    ax.set_yscale('log')
    _log_axis(ax.xaxis, f[0], f[-1])
    ax.set_xlim(f[0], f[-1])
    top = max(float(np.max(accel_psd_to_g2(v))) for v in (
        load.component_psd, load.interface_psd, load.bare_psd, load.input_psd, *extra))
    high = 10 ** math.ceil(math.log10(top) + 0.15)
    ax.set_ylim(high * 1e-6, high)
    ax.yaxis.set_major_locator(LogLocator(numticks=12))
    ax.yaxis.set_major_formatter(FuncFormatter(_plain_tick))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel('acceleration PSD [g^2/Hz]')


def plot_rank(rows: list[MountingRank], path: str | None = None, *, title: str = '',
              inputs: dict | None = None) -> Figure:
    """Envelope [g] of every mounting position, worst at the top, labelled in full."""
    with _report_style():
        height = max(3.0, 1.4 + 0.19 * len(rows))
        fig, ax = _new_figure((FIGURE_SIZE_IN[0], height))
        sigma = [float(accel_to_g(r.sigma)) for r in rows]
        places = np.arange(len(rows))[::-1]
        ax.barh(places, sigma, color='#0072B2', edgecolor='#000000', linewidth=0.5)
        ax.set_yticks(places, [f'node {r.node_id} {r.direction} (excitation {r.excitation})'
                               for r in rows])
        for y, s, r in zip(places, sigma, rows):
            ax.text(s, y, f' {s:.1f} g at {r.fc_hz:.0f} Hz', va='center',
                    fontsize=FONT_SIZE_PT - 1.5)
        ax.set_xlim(0, 1.25 * max(sigma))
        ax.set_ylim(-0.7, len(rows) - 0.3)
        ax.grid(False, axis='y')
        ax.set_xlabel('largest RMS component acceleration over f_c [g]')
        ax.set_ylabel('mounting position (node, component direction)')
        _title(fig, ax, 'Mounting positions by envelope, worst first',
               _input_lines(inputs, title) if inputs else [title])
        return _finish(fig, path)


def plot_tuning(tuning: Tuning, path: str | None = None, *, title: str = '',
                inputs: dict | None = None) -> Figure:
    """Plot sigma [g] against f_c [Hz], the ranges to avoid shaded, the least sigma marked."""
    with _report_style():
        fig, ax = _new_figure()
        ax.plot(tuning.fc_hz, accel_to_g(tuning.sigma), label='component sigma', **{
            **_style(0), 'marker': None})
        allowable = float(accel_to_g(tuning.allowable))
        ax.axhline(allowable, color=REFERENCE_GREY, ls='--', lw=1.2,
                   label=f'allowable {allowable:.2f} g')
        for k, (lo, hi) in enumerate(tuning.avoid_hz):
            ax.axvspan(lo, hi, color='#D55E00', alpha=0.18, lw=0,
                       label='f_c to avoid (sigma above the allowable)' if k == 0 else None)
        best = float(accel_to_g(tuning.best_sigma))
        bound = f', on the {tuning.best_on_bound} bound' if tuning.best_on_bound else ''
        what = 'best f_c' if tuning.meets_allowable else 'least sigma (above the allowable)'
        ax.plot([tuning.best_fc_hz], [best], ls='none', marker='*', ms=12, color='#009E73',
                mec='#000000', zorder=5, clip_on=False,
                label=f'{what}: {tuning.best_fc_hz:.1f} Hz, {best:.2f} g{bound}')
        low, high = tuning.fc_bounds_hz
        _log_axis(ax.xaxis, low, high)
        ax.set_xlim(low, high)
        ax.set_ylim(0, 1.12 * max(float(np.max(accel_to_g(tuning.sigma))), allowable))
        ax.set_xlabel('hard-mounted frequency f_c [Hz]')
        ax.set_ylabel('RMS component acceleration sigma [g]')
        mass = tuning.component_mass
        k_high = mass * (2 * np.pi * high) ** 2
        scale, unit = next((s, u) for s, u in ((1e6, 'MN/m'), (1e3, 'kN/m'), (1.0, 'N/m'))
                           if k_high >= 10 * s or s == 1.0)
        top = ax.secondary_xaxis('top', functions=(
            lambda f: mass * (2 * np.pi * np.asarray(f)) ** 2 / scale,
            lambda k: np.sqrt(np.maximum(k, 0) * scale / mass) / (2 * np.pi)))
        top.set_xlabel(f'connection stiffness k_c = m_c (2 pi f_c)^2 [{unit}]')
        _log_axis(top.xaxis, mass * (2 * np.pi * low) ** 2 / scale, k_high / scale, scale=False)
        details = _input_lines(inputs, title) if inputs else [title]
        _title(fig, ax, f'Connection tuning for m_c = {mass:.4g} kg', details)
        _legend(fig)
        return _finish(fig, path)


def plot_assembly(assembly: AssemblyLoad, path: str | None = None, *,
                  inputs: dict | None = None) -> Figure:
    """`plot_psds` of each component of an assembly, one axes each, with its PSD alone."""
    loads = assembly.components
    with _report_style():
        width, height = FIGURE_SIZE_IN
        fig = Figure(figsize=(width, 1.0 + 0.62 * height * len(loads)), layout='constrained')
        axes = fig.subplots(len(loads), 1, sharex=True, squeeze=False)[:, 0]
        for j, (ax, load, alone) in enumerate(zip(axes, loads, assembly.alone)):
            _draw_psds(ax, load)
            ax.plot(alone.freq_hz, np.maximum(accel_psd_to_g2(alone.component_psd), 1e-30),
                    label='component alone on the structure',
                    **dict(color='#009E73', ls=(0, (6, 2, 1, 2)), lw=1.2))
            _psd_axes(ax, load, extra=(alone.component_psd,))
            ax.set_title(f'{j + 1}: {_case_line(load)}: sigma {accel_to_g(load.sigma):.2f} g '
                         f'(alone {accel_to_g(alone.sigma):.2f} g)', fontsize=FONT_SIZE_PT - 1)
            for line in ax.get_lines():         # one legend for all: the same kinds of curve
                label = line.get_label()
                if j:
                    line.set_label('_' + label)
                elif label.startswith('f_c ='):
                    line.set_label("the component's f_c")
                elif label == 'mount, with the component':
                    line.set_label('mount, with every component')
            if j < len(loads) - 1:
                ax.set_xlabel('')
        fig.suptitle(f'Acceleration PSDs of {len(loads)} components on one structure',
                     fontweight='bold')
        if inputs:
            axes[0].set_title('\n'.join([*_input_lines(inputs)[1:], axes[0].get_title()]),
                              fontsize=FONT_SIZE_PT - 1)
        _legend(fig)
        return _finish(fig, path)


def plot_test_spec(load: ComponentLoad, derived: DerivedSpec, path: str | None = None, *,
                   inputs: dict | None = None) -> Figure:
    """The PSDs of `plot_psds`, the derived test specification and its floor [g^2/Hz]."""
    with _report_style():
        fig, ax = _new_figure()
        _draw_psds(ax, load)
        spec = derived.spec
        grms = float(accel_to_g(spec.rms()))
        covered = float(accel_to_g(math.sqrt(derived.covered_mean_square)))
        if derived.floor is not None:
            f = np.geomspace(load.freq_hz[0], load.freq_hz[-1], 400)
            floor = accel_psd_to_g2(derived.floor(f))
            shown = floor > 0
            ax.plot(f[shown], floor[shown], color='#009E73', ls=(0, (6, 2, 1, 2)), lw=1.2,
                    label=f'floor: {derived.floor.name}')
        ax.plot(spec.freq_hz, accel_psd_to_g2(spec.level), color='#CC79A7', ls='-', lw=2.4,
                marker='s', ms=5.5, mfc='#ffffff', mec='#000000', zorder=4, clip_on=False,
                label=f'test spec: {len(spec.freq_hz)} breakpoints, {grms:.2f} grms '
                      f'(mount {covered:.2f} grms)')
        _psd_axes(ax, load, extra=(spec.level,))
        _title(fig, ax, f'Test specification at the mount: {grms:.2f} grms',
               [*(_input_lines(inputs, _case_line(load)) if inputs else [_case_line(load)]),
                f'slopes within +/-{derived.max_slope_db_per_octave:g} dB/oct, at most '
                f'{derived.max_breakpoints} breakpoints'])
        _legend(fig)
        return _finish(fig, path)
