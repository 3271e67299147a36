"""
Benchmark: this tree against an earlier revision, by each one's own sweep headline.

Each round runs `bench/bench_sweep.py --headline-only` of the baseline revision (checked out
into a temporary folder) and of this tree, one after the other, so both see the same machine
load; a first round of each compiles the kernels and is not counted. Prints, per rate
(single evaluations, modal and receptance sweep points per second), the median over the
rounds of this tree's rate over the baseline's: a ratio of 1 or more is no slower.

    .venv/bin/python bench/bench_revisions.py [--baseline ee2ab63] [--rounds 5]
        [--json bench/results/bench_revisions.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RATES = ('single', 'modal', 'receptance')


def headline(tree: str, scratch: str) -> dict:
    """One run of `tree`'s sweep headline: its rates [1/s], by name."""
    out = os.path.join(scratch, 'headline.json')
    env = dict(os.environ, PYTHONPATH=tree)
    subprocess.run([sys.executable, os.path.join(tree, 'bench', 'bench_sweep.py'),
                    '--headline-only', '--json', out], cwd=tree, env=env, check=True,
                   stdout=subprocess.DEVNULL)
    with open(out) as handle:
        return json.load(handle)['headline']['rates_per_s']


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    parser.add_argument('--baseline', default='ee2ab63', help='git revision to compare with')
    parser.add_argument('--rounds', type=int, default=5)
    parser.add_argument('--json', default='', help='also write the figures to this file')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        baseline = os.path.join(scratch, 'baseline')
        os.mkdir(baseline)
        archive = subprocess.run(['git', '-C', ROOT, 'archive', args.baseline],
                                 check=True, capture_output=True).stdout
        subprocess.run(['tar', '-x', '-C', baseline], input=archive, check=True)
        trees = {'baseline': baseline, 'this': ROOT}
        for tree in trees.values():
            headline(tree, scratch)                                  # compile, not counted
        runs = {name: [] for name in trees}
        for _ in range(args.rounds):
            for name, tree in trees.items():
                runs[name].append(headline(tree, scratch))
    ratios = {rate: statistics.median(this[rate] / base[rate]
                                      for this, base in zip(runs['this'], runs['baseline']))
              for rate in RATES}
    print(f'this tree against {args.baseline}, median of {args.rounds} alternating rounds:')
    for rate in RATES:
        base = statistics.median(run[rate] for run in runs['baseline'])
        this = statistics.median(run[rate] for run in runs['this'])
        print(f'  {rate:<11} {base:9.0f} -> {this:9.0f} per s   ratio {ratios[rate]:.2f}')
    if args.json:
        report = {'machine': f'{platform.machine()} {platform.processor()}, '
                             f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}',
                  'baseline': args.baseline, 'rounds': args.rounds,
                  'median_ratio_this_over_baseline': ratios, 'runs': runs}
        with open(args.json, 'w') as handle:
            json.dump(report, handle, indent=1)


if __name__ == '__main__':
    main()
