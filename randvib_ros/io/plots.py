"""
Figures as the paper draws them (Figs. 4-10), headless (matplotlib's Agg backend).

Each function returns the Figure it drew and writes it when given a path, so tests can look
at its axes and series. Figures are made without pyplot, so no display is ever needed.
"""

from __future__ import annotations

from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter
import numpy as np

from randvib_ros.core.analysis import ComponentLoad
from randvib_ros.core.design import MassAccelerationCurve, MountingRank, Tuning
from randvib_ros.core.psd import PsdSpec
from randvib_ros.core.sweep import SweepGrid
from randvib_ros.core.units import DIRECTIONS, accel_psd_to_g2, accel_to_g


def _finish(fig: Figure, path: str | None) -> Figure:
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=110)
    return fig


def _log_frequency_axis(ax) -> None:
    """Log frequency axis [Hz] labelled 1, 2, 5, 10, 20, ... in plain numbers, no overlaps."""
    ax.set_xscale('log')
    ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())


def plot_sweep(grid: SweepGrid, title: str = '', path: str | None = None) -> Figure:
    """Plot sigma [g] against f_c [Hz] for each mu, Miles dashed, envelope marked (Figs. 4-9)."""
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    order = np.argsort(grid.fc_hz)
    for mu, row in zip(grid.mu, accel_to_g(grid.sigma)):
        ax.plot(grid.fc_hz[order], row[order], label=f'mu = {mu:.3g}')
    ax.plot(grid.fc_hz[order], accel_to_g(grid.miles_sigma[0])[order], 'k--', label='Miles')
    ax.plot(grid.envelope_fc_hz, accel_to_g(grid.envelope_sigma), 'kv', label='envelope')
    _log_frequency_axis(ax)
    ax.set_xlabel('hard-mounted frequency f_c [Hz]')
    ax.set_ylabel('sigma of component acceleration [g]')
    ax.set_title(title or f'component acceleration ({grid.method} method)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(fig, path)


def plot_mass_acceleration(curve: MassAccelerationCurve, title: str = '',
                           path: str | None = None) -> Figure:
    """Plot the envelope [g] against mass [kg], Miles' line and the mu -> 0 limit (Fig. 10)."""
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    ax.plot(curve.component_mass, accel_to_g(curve.sigma), 'o-', label='coupled envelope')
    ax.axhline(accel_to_g(curve.miles_sigma), color='k', ls='--', label='Miles (max over f_c)')
    ax.axhline(accel_to_g(curve.limit_sigma), color='C2', ls=':',
               label='mu -> 0 limit (decoupled)')
    if curve.asymptote is not None:
        ax.axhline(accel_to_g(curve.asymptote.component_rms), color='C3', ls='-.',
                   label=f'Sec. III.B asymptote (mode {curve.asymptote.mode_number})')
    ax.set_xscale('log')
    ax.set_xlabel('component mass [kg]')
    ax.set_ylabel('largest sigma over f_c [g]')
    ax.set_title(title or 'mass-acceleration curve')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(fig, path)


def plot_psds(load: ComponentLoad, path: str | None = None) -> Figure:
    """Input, bare mount, coupled mount (the interface) and component PSDs [g^2/Hz], log-log."""
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    f = load.freq_hz
    for values, label in ((load.input_psd, 'base input'), (load.bare_psd, 'mount, bare'),
                          (load.interface_psd, 'mount, with component'),
                          (load.component_psd, 'component')):
        ax.loglog(f, np.maximum(accel_psd_to_g2(values), 1e-12), label=label)
    case = load.case
    ax.axvline(case.hard_mounted_frequency_hz, color='k', lw=0.8, ls=':', label='f_c')
    _log_frequency_axis(ax)
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel('acceleration PSD [g^2/Hz]')
    ax.set_title(f'node {case.node_id} {DIRECTIONS[case.axis]}, m_c = {case.component_mass:.3g}'
                 f' kg, f_c = {case.hard_mounted_frequency_hz:g} Hz: '
                 f'sigma = {accel_to_g(load.sigma):.2f} g')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(fig, path)


def plot_rank(rows: list[MountingRank], path: str | None = None) -> Figure:
    """Envelope [g] of every mounting position, worst first."""
    fig = Figure(figsize=(max(6, 0.3 * len(rows)), 4.5))
    ax = fig.add_subplot()
    labels = [f'{r.node_id}{r.direction}/{r.excitation}' for r in rows]
    ax.bar(range(len(rows)), [accel_to_g(r.sigma) for r in rows])
    ax.set_xticks(range(len(rows)), labels, rotation=90, fontsize=7)
    ax.set_xlabel('node, component direction / excitation')
    ax.set_ylabel('largest sigma over f_c [g]')
    ax.set_title('mounting positions by envelope')
    return _finish(fig, path)


def plot_tuning(tuning: Tuning, path: str | None = None) -> Figure:
    """Plot sigma [g] against f_c [Hz], the ranges to avoid shaded, the best f_c marked."""
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    ax.plot(tuning.fc_hz, accel_to_g(tuning.sigma), label='sigma')
    ax.axhline(accel_to_g(tuning.allowable), color='k', ls='--', label='allowable')
    for lo, hi in tuning.avoid_hz:
        ax.axvspan(lo, hi, color='C3', alpha=0.2)
    ax.plot([tuning.best_fc_hz], [accel_to_g(tuning.best_sigma)], 'g*', ms=12,
            label=f'best f_c {tuning.best_fc_hz:.1f} Hz')
    _log_frequency_axis(ax)
    ax.set_xlabel('hard-mounted frequency f_c [Hz]')
    ax.set_ylabel('sigma of component acceleration [g]')
    ax.set_title(f'connection tuning, m_c = {tuning.component_mass:.3g} kg')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(fig, path)


def plot_test_spec(load: ComponentLoad, spec: PsdSpec, path: str | None = None) -> Figure:
    """Coupled mount PSD and the breakpoint specification enveloping it [g^2/Hz]."""
    fig = plot_psds(load)
    ax = fig.axes[0]
    ax.loglog(spec.freq_hz, accel_psd_to_g2(spec.level), 'ks-', label=f'test spec '
              f'{accel_to_g(spec.rms()):.2f} grms')
    ax.legend(fontsize=8)
    return _finish(fig, path)
