"""
Benchmark: sweep throughput of the batched engine, as ratios to baselines in the same run.

Part 1 (the issue's headline): case A (node 8, x, all 24 modes of the paper truss), 500 f_c
x 5 mu. Rates in evaluations per second of
  (a) a loop of single evaluations (`evaluate_component`, the one-point path),
  (b) the direct FRF of the complete FE model (`core.reference`, adaptive quadrature),
  (c) the batched sweep, 'modal' method (coupled eigenproblems in batches),
  (d) the batched sweep, 'receptance' method (rank-one coupling on a quadrature grid),
with (c) checked against (a) to 1e-9 relative. (a) and (b) run on evenly spread subsets of
the points and are extrapolated (their cost per point does not depend on the point).

Part 2: growth with problem size, 8, 24, 100 and 400 modes (cantilever trusses of 2, 6, 25
and 100 bays) and 1e3 to 1e6 points: time and peak traced memory (tracemalloc) per run,
stopping a method's series once a run takes longer than --budget seconds.

    .venv/bin/python bench/bench_sweep.py [--budget 20] [--json bench/results/bench_sweep.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import tracemalloc

import numpy as np

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.damping import Damping
from randvib_ros.core.extraction import extract_modes
from randvib_ros.core.placement import PlacementSpec, resolve_placement
from randvib_ros.core.psd import preset_psd
from randvib_ros.core.reference import direct_response
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.sweep import component_mean_squares
from randvib_ros.core.truss import assemble_truss, cantilever_truss
from randvib_ros.io.models import load_fe_model, load_model


def machine() -> str:
    cpu = 'unknown cpu'
    try:
        with open('/proc/cpuinfo') as handle:
            cpu = next(line.split(':', 1)[1].strip() for line in handle
                       if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    return (f'{platform.machine()} {cpu}, {os.cpu_count()} cores, Python '
            f'{platform.python_version()}, numpy {np.__version__}, load average '
            f'{os.getloadavg()[0]:.2f}')


def timed(func, *args, **kwargs):
    start = time.perf_counter()
    result = func(*args, **kwargs)
    return result, time.perf_counter() - start


def headline(report: dict) -> None:
    model, fe, psd = load_model(), load_fe_model('builtin:paper_truss'), preset_psd('paper')
    fc = np.geomspace(20, 500, 500)
    mu = np.array([1e-3, 3e-3, 1e-2, 3e-2, 1e-1])
    masses, fcs = np.repeat(mu * model.total_mass, len(fc)), np.tile(fc, len(mu))
    n = len(masses)
    subset = np.linspace(0, n - 1, 50).astype(int)

    def singles():
        return [evaluate_component(model, psd, PlacementSpec(node_id=8, direction='x'),
                                   ComponentSpec(mu=m, fc_hz=f)).sigma
                for m, f in zip(masses[subset] / model.total_mass, fcs[subset])]

    singles()                      # warm up: the compiled kernel loads on first use
    single, t_single = timed(singles)
    dof = int(np.flatnonzero((fe.dof_node_ids == 8) & (fe.dof_axes == 0))[0])
    direct_subset = subset[::5]

    def directs():
        return [direct_response(fe, dof, m, f, np.array([1.0, 0, 0]),
                                Damping.constant(0.05)).mean_squares(psd, rtol=1e-9)[0]
                for m, f in zip(masses[direct_subset], fcs[direct_subset])]

    _, t_direct = timed(directs)
    rates = {'single': len(subset) / t_single, 'direct_frf': len(direct_subset) / t_direct}
    for method in ('modal', 'receptance'):
        where = resolve_placement(model, psd, PlacementSpec(node_id=8, direction='x',
                                                            method=method))
        component_mean_squares(where, psd, masses[:10], fcs[:10])          # warm up
        ms, t = timed(component_mean_squares, where, psd, masses, fcs)
        rates[method] = n / t
        if method == 'modal':
            agreement = float(np.max(np.abs(np.sqrt(ms[subset]) / np.array(single) - 1)))
    report['headline'] = {
        'points': n, 'rates_per_s': rates,
        'modal_over_single': rates['modal'] / rates['single'],
        'modal_over_direct': rates['modal'] / rates['direct_frf'],
        'receptance_over_single': rates['receptance'] / rates['single'],
        'receptance_over_direct': rates['receptance'] / rates['direct_frf'],
        'max_relative_difference_modal_vs_single': agreement,
    }
    print(f'case A, {n} points: evaluations per second')
    for name, rate in rates.items():
        print(f'  {name:12s} {rate:12.0f}')
    h = report['headline']
    print(f'  modal batch / single loop  {h["modal_over_single"]:8.1f} x (target >= 20)')
    print(f'  modal batch / direct FRF   {h["modal_over_direct"]:8.1f} x (target >= 200)')
    print(f'  receptance / single loop   {h["receptance_over_single"]:8.1f} x')
    print(f'  largest |sigma_batch / sigma_single - 1| = {agreement:.2e} (target <= 1e-9)')


def scaling(report: dict, budget: float) -> None:
    psd = preset_psd('paper')
    rows = []
    print('problem size: modes, points, method -> seconds, peak traced MiB')
    for bays, label in ((2, 8), (6, 24), (25, 100), (100, 400)):
        model = extract_modes(assemble_truss(cantilever_truss(bays))).model
        tip = int(model.dof_node_ids.max() - bays)                  # bottom-chord tip node
        for method in ('modal', 'receptance'):
            where = resolve_placement(model, psd, PlacementSpec(node_id=tip, direction='y',
                                                                method=method))
            for points in (1_000, 10_000, 100_000, 1_000_000):
                rng = np.random.default_rng(points)
                masses = rng.uniform(1e-4, 0.1, points) * model.total_mass
                fcs = np.exp(rng.uniform(np.log(5.0), np.log(500.0), points))
                tracemalloc.start()
                _, seconds = timed(component_mean_squares, where, psd, masses, fcs)
                peak = tracemalloc.get_traced_memory()[1] / 2**20
                tracemalloc.stop()
                rows.append({'modes': label, 'points': points, 'method': method,
                             'seconds': seconds, 'peak_mib': peak,
                             'rate_per_s': points / seconds})
                print(f'  {label:4d} {points:8d} {method:10s} {seconds:9.3f} s '
                      f'{peak:8.1f} MiB  {points / seconds:10.0f} /s')
                if seconds > budget:
                    break
    report['scaling'] = rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--budget', type=float, default=20.0,
                        help='stop a series once one run exceeds this many seconds')
    parser.add_argument('--json', default='', help='also write the figures to this file')
    parser.add_argument('--headline-only', action='store_true')
    args = parser.parse_args()
    report = {'machine': machine()}
    print(report['machine'])
    headline(report)
    if not args.headline_only:
        scaling(report, args.budget)
    if args.json:
        with open(args.json, 'w') as handle:
            json.dump(report, handle, indent=1)


if __name__ == '__main__':
    main()
