"""
Hostile inputs: what they cost the node, as ratios to a baseline in the same run.

Three measurements:

- ``psd``: evaluation time on a PSD of many sloped breakpoints against the 'paper' PSD (two
  breakpoints), in this process, each with its own placement cache as the node keeps one:
  `core.psd.MAX_BREAKPOINTS` breakpoints (the most the node accepts now) and 200 000 (the
  issue's 2.96 MB `psd`, refused now; timed where the code under test accepts it).
- ``modes``: a node process's resident memory after `--padded` valid evaluate requests whose
  `modes` is padded to 8 MB (each padding distinct), against its memory after as many plain
  requests; the requests' answers (accepted or refused) are counted.
- ``goals``: the node's resident memory right after `--goals` sweep goals of `--goal-points`
  points (refused: over `max_sweep_points`) and 12 s later, against its memory before.

``--source DIR`` runs the measurements on another checkout's code (e.g. the main branch) for
a before/after comparison: the node process and this process import the package from DIR.

Usage::

    python bench/bench_hostile.py --json bench/results/bench_hostile.json
    python bench/bench_hostile.py --source /path/to/other/checkout

Loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); ROS_DOMAIN_ID kept if set.
"""

from __future__ import annotations

import argparse
import array
import json
import os
from pathlib import Path
import platform
import signal
import statistics
import subprocess
import sys
import time
import warnings

ROOT = Path(__file__).resolve().parents[1]
NAMESPACE = '/hostile_bench'
PADDED_MODES_BYTES = 8 << 20
"""Length of each padded `modes` string [B] (the issue's 8 MB)."""


def _commit(source: Path) -> str:
    """The git commit of the checkout the measured code comes from ('' outside git)."""
    done = subprocess.run(['git', '-C', str(source), 'rev-parse', '--short', 'HEAD'],
                          capture_output=True, text=True)
    return done.stdout.strip()


def ros_environment(source: Path) -> dict:
    """This process's environment for ROS on loopback, with `source` importable first."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.setdefault('ROS_DOMAIN_ID', str(101 + os.getpid() % 100))
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(source), env.get('PYTHONPATH', ''))
                                        if p)
    return env


def rss_mb(pid: int) -> float:
    """Resident set size of process `pid` [MB] (VmRSS)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f'no VmRSS for pid {pid}')


def sloped_psd_text(count: int) -> str:
    """`count` breakpoints [Hz:g^2/Hz] from 20 Hz, each segment sloped (the issue's form)."""
    return ','.join(f'{20 + 0.01 * k:.2f}:{0.01 + 1e-7 * k:.7f}' for k in range(count))


def time_psd(repeats: int) -> dict:
    """Median evaluation time [s] per PSD and its ratio to the 'paper' PSD."""
    from randvib_ros.core.analysis import evaluate_component
    from randvib_ros.core.errors import RandvibError, RandvibWarning
    from randvib_ros.core.placement import PlacementCache, PlacementSpec
    from randvib_ros.core.requests import ComponentSpec
    from randvib_ros.io.models import load_model
    from randvib_ros.io.psd_files import resolve_psd

    try:
        from randvib_ros.core.psd import MAX_BREAKPOINTS
    except ImportError:                          # code from before the limit
        MAX_BREAKPOINTS = 200
    model = load_model()
    out = {}
    cases = {'paper': 'paper', f'{MAX_BREAKPOINTS} sloped': sloped_psd_text(MAX_BREAKPOINTS),
             '200000 sloped': sloped_psd_text(200_000)}
    for label, text in cases.items():
        try:
            psd = resolve_psd(text)
        except RandvibError as exc:
            out[label] = {'refused': str(exc)}
            continue
        cache = PlacementCache(model, psd)
        times = []
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RandvibWarning)
            for k in range(repeats if len(psd.freq_hz) < 10_000 else 2):
                started = time.perf_counter()
                evaluate_component(model, psd, PlacementSpec(node_id=8, direction='x'),
                                   ComponentSpec(fc_hz=144.4 + 0.1 * k, mu=0.01), placements=cache)
                times.append(time.perf_counter() - started)
        out[label] = {'median_s': statistics.median(times), 'breakpoints': len(psd.freq_hz)}
    base = out['paper']['median_s']
    for entry in out.values():
        if 'median_s' in entry:
            entry['ratio_to_paper'] = entry['median_s'] / base
    return out


class NodeUnderTest:
    """A node process and a client node in this process."""

    def __init__(self, source: Path, log: Path, *ros_args: str):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        env = ros_environment(source)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
        self._log = open(log, 'w')
        self.popen = subprocess.Popen(
            [sys.executable, '-m', 'randvib_ros.node.server', '--ros-args', '-r',
             f'__ns:={NAMESPACE}', *ros_args], env=env, stdout=self._log,
            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=source)
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('hostile_bench_client', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def wait(self, future, timeout_s: float = 120.0):
        self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            raise RuntimeError(f'no answer in {timeout_s} s')
        return future.result()

    def close(self) -> int:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
        self.popen.send_signal(signal.SIGINT)
        status = self.popen.wait(timeout=60)
        self._log.close()
        return status


def client_qos():
    """The project's client QoS (`randvib_ros.client.client_qos`)."""
    from randvib_ros.node.client import client_qos as project_client_qos

    return project_client_qos()


def padded_modes(source: Path, count: int, log: Path) -> dict:
    """Node RSS [MB] after `count` plain and then `count` padded requests."""
    from randvib_interfaces.srv import EvaluateComponent

    graph = NodeUnderTest(source, log)
    try:
        client = graph.node.create_client(EvaluateComponent,
                                          f'{NAMESPACE}/randvib/evaluate_component',
                                          qos_profile=client_qos())
        if not client.wait_for_service(timeout_sec=120):
            raise RuntimeError('no evaluate service')
        base = dict(node_id=8, direction='x', hard_mounted_frequency=144.4, mass_ratio=0.01)
        time.sleep(1.0)
        idle = rss_mb(graph.popen.pid)
        for k in range(count):
            graph.wait(client.call_async(EvaluateComponent.Request(
                **base, modes='1-24' + ' ' * k)))
        plain = rss_mb(graph.popen.pid)
        answers = {'accepted': 0, 'refused': 0}
        started = time.monotonic()
        for k in range(count):
            modes = ' ' * (PADDED_MODES_BYTES - 4 - k) + '1-24'    # each key a new string
            response = graph.wait(client.call_async(EvaluateComponent.Request(**base,
                                                                              modes=modes)))
            answers['accepted' if response.success else 'refused'] += 1
        elapsed = time.monotonic() - started
        time.sleep(2.0)
        padded = rss_mb(graph.popen.pid)
        message = '' if response.success else response.message
    finally:
        status = graph.close()
    return {'requests': count, 'rss_idle_mb': idle, 'rss_after_plain_mb': plain,
            'rss_after_padded_mb': padded,
            'growth_per_padded_byte': (padded - plain) / (count * PADDED_MODES_BYTES / 2**20),
            'answers': answers, 'last_refusal': message, 'padded_seconds': elapsed,
            'node_exit_status': status}


def oversized_goals(source: Path, count: int, points: int, log: Path) -> dict:
    """Node RSS [MB] before, just after and 12 s after `count` refused goals."""
    from randvib_interfaces.action import Sweep

    from randvib_ros.node.client import sweep_client

    graph = NodeUnderTest(source, log)
    try:
        sweep = sweep_client(graph.node, f'{NAMESPACE}/randvib')
        if not sweep.wait_for_server(timeout_sec=120):
            raise RuntimeError('no sweep server')
        time.sleep(1.0)
        before = rss_mb(graph.popen.pid)
        fc = array.array('d', [100.0]) * points
        messages = []
        peak = before
        for _ in range(count):
            handle = graph.wait(sweep.send_goal_async(Sweep.Goal(node_id=8, direction='x',
                                                                 fc_hz=fc, mu=[0.01])))
            result = graph.wait(handle.get_result_async())
            messages.append(result.result.message)
            peak = max(peak, rss_mb(graph.popen.pid))
        after = rss_mb(graph.popen.pid)
        time.sleep(12.0)
        later = rss_mb(graph.popen.pid)
        sweep.destroy()
    finally:
        status = graph.close()
    return {'goals': count, 'points': points, 'goal_bytes': 8 * points,
            'rss_before_mb': before, 'rss_peak_mb': peak, 'rss_after_mb': after,
            'rss_12s_later_mb': later, 'held_per_goal_mb': (after - before) / count,
            'refusal': messages[-1], 'node_exit_status': status}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--source', type=Path, default=ROOT,
                        help='checkout whose package is measured (default: this one)')
    parser.add_argument('--repeats', type=int, default=200, help='evaluations per PSD')
    parser.add_argument('--padded', type=int, default=60, help='8 MB-modes requests')
    parser.add_argument('--goals', type=int, default=8, help='oversized sweep goals')
    parser.add_argument('--goal-points', type=int, default=10_000_000)
    parser.add_argument('--only', choices=('psd', 'modes', 'goals'), action='append')
    parser.add_argument('--json', type=Path, help='also write the figures here')
    args = parser.parse_args(argv)
    sys.path.insert(0, str(args.source))

    logs = Path(os.environ.get('TMPDIR', '/tmp'))
    only = args.only or ['psd', 'modes', 'goals']
    report = {'source_commit': _commit(args.source),
              'machine': f'{platform.processor() or platform.machine()}, '
                         f'{os.cpu_count()} CPUs, Python {platform.python_version()}'}
    if 'psd' in only:
        report['psd'] = time_psd(args.repeats)
    if 'modes' in only:
        report['modes'] = padded_modes(args.source, args.padded, logs / 'bench_hostile_m.log')
    if 'goals' in only:
        report['goals'] = oversized_goals(args.source, args.goals, args.goal_points,
                                          logs / 'bench_hostile_g.log')
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
