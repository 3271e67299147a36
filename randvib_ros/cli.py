"""The `randvib` command: analysis without ROS; ROS and log tools import rclpy only when run."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import warnings

import numpy as np

from randvib_ros import __version__
from randvib_ros.core.analysis import DEFAULT_DURATION_S, evaluate_component
from randvib_ros.core.coupled import METHODS
from randvib_ros.core.damping import DEFAULT_DAMPING_RATIO, Damping
from randvib_ros.core.design import (
    envelope_spec,
    mass_acceleration_curve,
    rank_mountings,
    tune_connection,
)
from randvib_ros.core.errors import InputError, RandvibError
from randvib_ros.core.modal import parse_mode_spec
from randvib_ros.core.sweep import sweep_component
from randvib_ros.core.units import DIRECTIONS, STANDARD_GRAVITY
from randvib_ros.io.models import DEFAULT_MODEL, cutoff_for_psd, load_model
from randvib_ros.io.output_files import CSV_SUFFIXES, PLOT_SUFFIXES, OutputPath
from randvib_ros.io.progress import QUIET_HELP, ProgressBar
from randvib_ros.io.psd_files import DEFAULT_PSD, resolve_psd
from randvib_ros.io.report import (
    curve_to_dict,
    load_to_dict,
    mass_acceleration_csv,
    modes_to_dict,
    rank_to_dict,
    spec_to_dict,
    sweep_to_dict,
    tuning_to_dict,
)
from randvib_ros.node.commands import EXIT_INTERRUPTED

DEFAULT_ENVELOPE_MU = '1e-6,1e-5,1e-4,1e-3,3e-3,1e-2,3e-2,0.1'

EXIT_BAD_INPUT = 2
EXIT_CHECK_FAILED = 1

COMMAND_MODULES: tuple[str, ...] = ('randvib_ros.node.commands', 'randvib_ros.model_cli',
                                    'randvib_ros.node.bag_commands')
"""Modules adding subcommand groups: each has `register(subparsers)` and imports ROS or
MCAP only inside the functions it runs, so analysis commands never load them."""


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line on stderr, exit status 2."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {message}\n')


def parse_float_list(text: str, field: str, log_range: bool = True) -> np.ndarray:
    """A comma list 'a,b,c' or, with `log_range`, 'START:STOP:N' log-spaced."""
    try:
        if log_range and text.count(':') == 2:
            start, stop, count = text.split(':')
            if int(count) < 1:
                raise ValueError
            return np.geomspace(float(start), float(stop), int(count))
        return np.array([float(v) for v in text.split(',')])
    except ValueError:
        shape = "'a,b,c' or 'START:STOP:N'" if log_range else "'a,b,c'"
        raise InputError(f'{field} must be numbers {shape}, got {text!r}') from None


def parse_damping(text: str) -> Damping:
    """'0.05' (one ratio) or a table 'F:Z,F:Z' of frequency [Hz] and ratio [-]."""
    if ':' not in text:
        try:
            return Damping.constant(float(text))
        except ValueError:
            raise InputError(f'damping must be a ratio or a table F:Z,F:Z, got {text!r}') from None
    try:
        pairs = [tuple(float(v) for v in item.split(':')) for item in text.split(',')]
        freq, ratio = zip(*pairs)
    except ValueError:
        raise InputError(f'damping must be a ratio or a table F:Z,F:Z, got {text!r}') from None
    return Damping(np.array(freq), np.array(ratio))


def _add_model_options(parser):
    parser.add_argument('--model', default=DEFAULT_MODEL,
                        help=f'model source (default {DEFAULT_MODEL})')
    parser.add_argument('--json', action='store_true', help='print one JSON object')


def _add_placement_options(parser, node_required: bool = True):
    if node_required:
        parser.add_argument('--node', type=int, required=True,
                            help='node carrying the component')
        parser.add_argument('--direction', default='x', choices=DIRECTIONS,
                            help='component direction (default x)')
    parser.add_argument('--excitation', default='',
                        help="base input: x, y, z, 'xyz' (uncorrelated) or 'ax,ay,az' "
                             '(default: the component direction)')
    parser.add_argument('--psd', default=DEFAULT_PSD,
                        help="preset (paper, gevs-qual, gevs-acceptance), CSV file, or "
                             "breakpoints 'F:S,F:S' (default paper: 0.02 g^2/Hz, 1-500 Hz)")
    parser.add_argument('--psd-unit', default='g2', choices=('g2', 'si'),
                        help='levels of PSD files and breakpoints: g^2/Hz or (m/s^2)^2/Hz')
    parser.add_argument('--damping', default=str(DEFAULT_DAMPING_RATIO),
                        help="damping ratio [-] or table 'F:Z,F:Z' (default 0.05)")
    parser.add_argument('--modes', default='all',
                        help="'all' (default), 'auto' (1 %% effective-mass rule) or '1-5,7'")
    parser.add_argument('--method', default='modal', choices=METHODS,
                        help="'modal' (default), 'paper' (Eq. 19 as printed) or 'receptance' "
                             '(rank-one, separate damping)')
    parser.add_argument('--plot', metavar='FILE.png', action=OutputPath, suffixes=PLOT_SUFFIXES,
                        help='draw the result to a .png, .pdf or .svg file')


def _add_mass_options(parser, many: bool, default_mu: str | None = None):
    mass = parser.add_mutually_exclusive_group(required=default_mu is None)
    mass.add_argument('--mass', help='component mass [kg]' + (', comma list' if many else ''))
    mass.add_argument('--mu', default=default_mu, help='mass ratio to the structure [-]'
                      + (', comma list' if many else '')
                      + (f' (default {default_mu})' if default_mu else ''))


def _add_quiet(parser):
    parser.add_argument('-q', '--quiet', action='store_true', help=QUIET_HELP)


def _add_fc_bounds(parser):
    parser.add_argument('--fc-min', type=float, help='lowest f_c searched [Hz] (default: band)')
    parser.add_argument('--fc-max', type=float, help='highest f_c searched [Hz] (default: band)')


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = _Parser(prog='randvib', description='Random-vibration loads on flight equipment '
                     'by the coupled modal method.')
    parser.add_argument('--version', action='version', version=f'randvib {__version__}')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)

    modes = sub.add_parser('modes', help='fixed-base modes and effective masses (Table 1)')
    _add_model_options(modes)
    modes.set_defaults(func=run_modes)

    evaluate = sub.add_parser('evaluate', help='one component: sigma, PSDs, Miles, force')
    _add_model_options(evaluate)
    _add_placement_options(evaluate)
    evaluate.add_argument('--fc', required=True, help='hard-mounted frequency f_c [Hz]')
    _add_mass_options(evaluate, many=False)
    evaluate.add_argument('--duration', type=float, default=DEFAULT_DURATION_S,
                          help='duration for the expected peak [s] (default 120)')
    evaluate.add_argument('--test-spec', type=int, default=0, metavar='N',
                          help='also derive a test specification of N log-log breakpoints '
                               'enveloping the mount PSD')
    evaluate.set_defaults(func=run_evaluate)

    sweep = sub.add_parser('sweep', help='sigma over a grid of f_c x mu, and its envelope')
    _add_model_options(sweep)
    _add_placement_options(sweep)
    sweep.add_argument('--fc', required=True, help="hard-mounted frequencies [Hz]: 'a,b,c' or "
                       "'START:STOP:N' log-spaced")
    _add_mass_options(sweep, many=True)
    _add_quiet(sweep)
    sweep.set_defaults(func=run_sweep)

    envelope = sub.add_parser('envelope', help='mass-acceleration curve: the largest sigma '
                              'over f_c against mass, beside Miles')
    _add_model_options(envelope)
    _add_placement_options(envelope)
    _add_mass_options(envelope, many=True, default_mu=DEFAULT_ENVELOPE_MU)
    _add_fc_bounds(envelope)
    envelope.add_argument('--csv', metavar='FILE.csv', action=OutputPath, suffixes=CSV_SUFFIXES,
                          help='write the curve as CSV')
    _add_quiet(envelope)
    envelope.set_defaults(func=run_envelope)

    rank = sub.add_parser('rank', help='every free node and direction by its envelope')
    _add_model_options(rank)
    _add_placement_options(rank, node_required=False)
    _add_mass_options(rank, many=False)
    _add_fc_bounds(rank)
    _add_quiet(rank)
    rank.set_defaults(func=run_rank)

    tune = sub.add_parser('tune', help='f_c ranges to avoid and the best connection stiffness')
    _add_model_options(tune)
    _add_placement_options(tune)
    _add_mass_options(tune, many=False)
    _add_fc_bounds(tune)
    tune.add_argument('--allowable', type=float,
                      help='sigma to stay below [g] (default: half the largest)')
    tune.set_defaults(func=run_tune)

    validate = sub.add_parser('validate', help='check the built-in truss against the paper')
    validate.add_argument('--json', action='store_true', help='print one JSON object')
    validate.set_defaults(func=run_validate)
    for module in COMMAND_MODULES:
        importlib.import_module(module).register(sub)
    return parser


def _options(args) -> dict:
    """Damping, modes and method of a command line."""
    return dict(damping=parse_damping(args.damping), modes=parse_mode_spec(args.modes),
                method=args.method)


def _request(args) -> dict:
    """Placement keywords (node, direction, excitation, options) of a command line."""
    return dict(node_id=args.node, direction=args.direction, excitation=args.excitation,
                **_options(args))


def _single_mass(args) -> dict:
    if args.mass:
        return {'component_mass': _one(args.mass, 'mass')}
    return {'mu': _one(args.mu, 'mu')}


def _many_masses(args) -> dict:
    if args.mass:
        return {'component_mass': parse_float_list(args.mass, 'mass', log_range=False)}
    return {'mu': parse_float_list(args.mu, 'mu', log_range=False)}


def _fc_bounds(args, psd) -> tuple[float, float] | None:
    if args.fc_min is None and args.fc_max is None:
        return None
    f_lo, f_hi = psd.band_hz
    return (args.fc_min or f_lo, args.fc_max or f_hi)


def _model_and_psd(args):
    """The model and PSD of `--model` and `--psd` (FE models solved up to the PSD's cutoff)."""
    psd = resolve_psd(args.psd, args.psd_unit)
    return load_model(args.model, default_cutoff_hz=cutoff_for_psd(psd)), psd


def run_modes(args) -> int:
    """Print the model's modes and effective masses."""
    model = load_model(args.model)
    data = modes_to_dict(model)
    if args.json:
        print(json.dumps(data))
        return 0
    axes = [DIRECTIONS[a] for a in model.axes]
    print(f'{data["name"]} ({model.source}): {model.mode_count} modes, '
          f'total mass {model.total_mass:.2f} kg')
    print('mode  frequency [Hz]  ' + '  '.join(f'Meff {a} [%]' for a in axes))
    for row in data['modes']:
        pct = '  '.join(f'{row["effective_mass_percent"][a]:10.2f}' for a in axes)
        print(f'{row["mode"]:4d}  {row["frequency_hz"]:14.2f}  {pct}')
    modal = '  '.join(f'{a} {data["modal_mass_kg"][a]:.2f} kg' for a in axes)
    print(f'sum of effective masses: {modal}')
    return 0


def run_evaluate(args) -> int:
    """Evaluate one component and print the result."""
    model, psd = _model_and_psd(args)
    fc = parse_float_list(args.fc, 'fc', log_range=False)
    if fc.size != 1:
        raise InputError(f'fc must be one frequency for evaluate, got {args.fc!r}')
    masses = {'component_mass': _one(args.mass, 'mass')} if args.mass else {
        'mass_ratio': _one(args.mu, 'mu')}
    load = evaluate_component(model, psd, hard_mounted_frequency_hz=float(fc[0]),
                              duration_s=args.duration, **masses, **_request(args))
    data = load_to_dict(load)
    spec = envelope_spec(load.freq_hz, load.interface_psd, args.test_spec) if (
        args.test_spec) else None
    if spec is not None:
        data['test_spec'] = spec_to_dict(spec)
    def draw(plots):
        if spec is None:
            plots.plot_psds(load, args.plot)
        else:
            plots.plot_test_spec(load, spec, args.plot)

    if _emit(args, data, draw):
        return 0
    print(f'component at node {data["node_id"]} {data["direction"]}, '
          f'm_c = {data["component_mass_kg"]:.4g} kg (mu = {data["mass_ratio"]:.4g}), '
          f'f_c = {data["hard_mounted_frequency_hz"]:g} Hz, method {data["method"]}, '
          f'psd {psd.name}')
    print(f'modes used: {_ranges(data["modes_used"])}')
    print(f'sigma        {data["sigma_g"]:9.3f} g   3-sigma {data["peak_3sigma_g"]:.2f} g, '
          f'expected peak in {args.duration:g} s {data["expected_peak_g"]:.2f} g')
    print(f'Miles        {data["miles_sigma_g"]:9.3f} g   ({data["miles_ratio"]:.3f} x sigma)')
    print(f'interface    {data["interface_sigma_g"]:9.3f} g   (bare structure '
          f'{data["bare_sigma_g"]:.3f} g)')
    print(f'force        {data["interface_force_rms_n"]:9.3f} N   RMS in the connection')
    coupled = ', '.join(f'{f:.1f}' for f in data['coupled_frequencies_hz'][:8])
    more = ', ...' if len(data['coupled_frequencies_hz']) > 8 else ''
    print(f'coupled frequencies [Hz]: {coupled}{more}')
    if spec is not None:
        print(f'test specification ({data["test_spec"]["grms"]:.2f} grms):')
        for f, level, slope in zip(spec.freq_hz, data['test_spec']['level_g2_per_hz'],
                                   [*data['test_spec']['slope_db_per_octave'], None]):
            after = '' if slope is None else f'   then {slope:+.2f} dB/oct'
            print(f'  {f:9.2f} Hz  {level:.4g} g^2/Hz{after}')
    return 0


def run_sweep(args) -> int:
    """Sweep f_c x mu and print sigma and the envelope."""
    model, psd = _model_and_psd(args)
    fc = parse_float_list(args.fc, 'fc')
    with ProgressBar('sweep', quiet=args.quiet) as bar:
        grid = sweep_component(model, psd, fc_hz=fc, progress=bar, **_many_masses(args),
                               **_request(args))
    data = sweep_to_dict(grid)
    title = f'node {args.node} {args.direction} ({grid.method} method)'
    if _emit(args, data, lambda plots: plots.plot_sweep(grid, title, args.plot)):
        return 0
    print(f'node {args.node} {args.direction}, {len(fc)} f_c x {len(grid.mu)} mu, '
          f'modes {_ranges(grid.modes_used)}')
    print('mu          mass [kg]   envelope [g]  at f_c [Hz]')
    for mu, mass, env, at in zip(data['mu'], data['component_mass_kg'],
                                 data['envelope_sigma_g'], data['envelope_fc_hz']):
        print(f'{mu:<10.4g}  {mass:9.4g}   {env:12.3f}  {at:11.2f}')
    return 0


def run_envelope(args) -> int:
    """The mass-acceleration curve of a placement."""
    model, psd = _model_and_psd(args)
    with ProgressBar('envelope', quiet=args.quiet) as bar:
        curve = mass_acceleration_curve(model, psd, fc_bounds_hz=_fc_bounds(args, psd),
                                        progress=bar, **_many_masses(args), **_request(args))
    data = curve_to_dict(curve)
    if args.csv:
        with open(args.csv, 'w') as handle:
            handle.write(mass_acceleration_csv(curve))
    title = f'mass-acceleration curve, node {args.node} {args.direction}'
    if _emit(args, data, lambda plots: plots.plot_mass_acceleration(curve, title, args.plot)):
        return 0
    print(f'node {args.node} {args.direction}: largest sigma over f_c against mass '
          f'(Miles: {data["miles_sigma_g"]:.2f} g whatever the mass)')
    print('mass [kg]     mu          envelope [g]  at f_c [Hz]')
    for mass, mu, env, at in zip(data['component_mass_kg'], data['mu'],
                                 data['envelope_sigma_g'], data['envelope_fc_hz']):
        print(f'{mass:<12.4g}  {mu:<10.4g}  {env:12.3f}  {at:11.2f}')
    print(f'mu -> 0 limit {data["limit_sigma_g"]:.3f} g at {data["limit_fc_hz"]:.2f} Hz')
    if curve.asymptote is not None:
        a = data['asymptote']
        print(f'Sec. III.B asymptote: mode {a["mode"]}, sigma_yc {a["mount_sigma_g"]:.3f} g x '
              f'Q_eff,TC {a["tuned_amplification"]:.3f} = {a["sigma_g"]:.3f} g')
    return 0


def run_rank(args) -> int:
    """Every free node and direction by its envelope for one component mass."""
    model, psd = _model_and_psd(args)
    masses = _single_mass(args)
    with ProgressBar('rank', quiet=args.quiet) as bar:
        rows = rank_mountings(model, psd, excitation=args.excitation or None,
                              fc_bounds_hz=_fc_bounds(args, psd), progress=bar, **masses,
                              **_options(args))
    data = rank_to_dict(rows)
    if _emit(args, data, lambda plots: plots.plot_rank(rows, args.plot)):
        return 0
    print('rank  node  direction  excitation  envelope [g]  at f_c [Hz]')
    for k, row in enumerate(data['positions'], start=1):
        print(f'{k:4d}  {row["node_id"]:4d}  {row["direction"]:>9}  {row["excitation"]:>10}'
              f'  {row["envelope_sigma_g"]:12.3f}  {row["envelope_fc_hz"]:11.2f}')
    return 0


def run_tune(args) -> int:
    """The f_c ranges to avoid and the f_c (stiffness) of least sigma for one component."""
    model, psd = _model_and_psd(args)
    allowable = None if args.allowable is None else args.allowable * STANDARD_GRAVITY
    tuning = tune_connection(model, psd, fc_bounds_hz=_fc_bounds(args, psd) or psd.band_hz,
                             allowable=allowable, **_single_mass(args), **_request(args))
    data = tuning_to_dict(tuning)
    if _emit(args, data, lambda plots: plots.plot_tuning(tuning, args.plot)):
        return 0
    print(f'node {args.node} {args.direction}, m_c = {tuning.component_mass:.4g} kg')
    avoid = ', '.join(f'{lo:.1f}-{hi:.1f} Hz' for lo, hi in tuning.avoid_hz) or 'none'
    print(f'f_c to avoid (sigma above {data["allowable_sigma_g"]:.2f} g): {avoid}')
    print(f'best f_c {data["best_fc_hz"]:.2f} Hz: sigma {data["best_sigma_g"]:.3f} g, '
          f'connection stiffness {data["best_stiffness_n_per_m"]:.4g} N/m')
    return 0


def run_validate(args) -> int:
    """Compare the built-in truss with the paper and the direct FRF; exit 1 on a failure."""
    from randvib_ros import validation
    from randvib_ros.core.psd import preset_psd

    model = load_model(DEFAULT_MODEL)
    psd = preset_psd('paper')
    table_1 = validation.table_1_rows(model)
    tables = validation.table_3_4_rows(model, psd)
    direct = validation.direct_frf_rows(DEFAULT_MODEL, psd)
    ok = all(r['ok'] for r in table_1 + tables + direct)
    if args.json:
        print(json.dumps({'ok': ok, 'table_1': table_1, 'tables_3_4': tables,
                          'direct_frf': direct}))
        return 0 if ok else EXIT_CHECK_FAILED
    print('Table 1: mode, frequency [Hz] paper/computed, Meff x, y [%] paper/computed')
    for r in table_1:
        (fp, xp, yp), (fc, xc, yc) = r['paper'], r['computed']
        print(f'  {r["mode"]}  {fp:6.1f} {fc:7.2f}   {xp:5.2f} {xc:5.2f}   {yp:5.2f} {yc:5.2f}'
              f'  {"ok" if r["ok"] else "FAIL"}')
    print("Tables 3-4 [g]: case f_c mu | present, 'paper' method (paper's modes) | "
          "NASTRAN, 'modal' method (all modes)")
    for r in tables:
        note = 'misprint' if r['misprint'] else ('ok' if r['ok'] else 'FAIL')
        print(f'  {r["case"]} {r["fc_hz"]:6.1f} {r["mu"]:<6g} | {r["present_g"]:6.2f} '
              f'{r["paper_method_g"]:6.2f} ({_percent(r["paper_method_g"], r["present_g"])})'
              f' | {r["nastran_g"]:6.2f} {r["modal_method_g"]:6.2f} '
              f'({_percent(r["modal_method_g"], r["nastran_g"])})  {note}')
    print('Direct FRF of the complete model [g]: case f_c mu | direct, modal, paper')
    for r in direct:
        print(f'  {r["case"]} {r["fc_hz"]:6.1f} {r["mu"]:<6g} | {r["direct_g"]:8.4f} '
              f'{r["modal_g"]:8.4f} {r["paper_g"]:8.4f}  {"ok" if r["ok"] else "FAIL"}')
    print('all checks pass' if ok else 'SOME CHECKS FAIL')
    return 0 if ok else EXIT_CHECK_FAILED


def _percent(value: float, reference: float) -> str:
    return f'{100 * (value / reference - 1):+5.2f} %'


def _emit(args, data: dict, draw=None) -> bool:
    """Draw the plot asked with --plot (`draw(plots)`); print the JSON asked with --json."""
    if draw is not None and getattr(args, 'plot', None):
        from randvib_ros.io import plots

        draw(plots)
    if args.json:
        print(json.dumps(data))
    return args.json


def _one(text: str, field: str) -> float:
    """The single number of an option."""
    values = parse_float_list(text, field, log_range=False)
    if values.size != 1:
        raise InputError(f'{field} must be one number for evaluate, got {text!r}')
    return float(values[0])


def _ranges(numbers: list[int]) -> str:
    """'1-5, 7-9' for [1, 2, 3, 4, 5, 7, 8, 9]."""
    parts, start = [], None
    for i, n in enumerate(numbers):
        if start is None:
            start = n
        if i + 1 == len(numbers) or numbers[i + 1] != n + 1:
            parts.append(f'{start}' if start == n else f'{start}-{n}')
            start = None
    return ', '.join(parts)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f'randvib: warning: {message}', file=sys.stderr)


def main(argv=None) -> int:
    """Entry point of the `randvib` command."""
    args = build_parser().parse_args(argv)
    warnings.showwarning = _show_warning
    try:
        return args.func(args)
    except RandvibError as exc:
        print(f'randvib: error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        # Ctrl-C in a command that does not handle it itself (the ROS tools do): no traceback.
        print('randvib: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The output went into a command that stopped reading (`| head`): not an error.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == '__main__':
    sys.exit(main())
