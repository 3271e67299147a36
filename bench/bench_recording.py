"""
Benchmark: the cost of MCAP recording on the evaluate service in each `log_flush` mode.

One `randvib` node process; this process calls its evaluate service back to back (f_c
varied per request) in blocks with recording off and on in each flush mode ('chunk',
'message', 'fsync'; the `log_flush` and `log_path` parameters set between blocks, each
block to its own file). Every cycle runs one block of each state, in an order rotated from
cycle to cycle, so that every state sees the same machine load. Reports the round-trip
latency p50/p99 per state and its ratio to recording off, then the bytes logged per
evaluation in each mode: file size on disk (zstd chunks, summary included) and the CDR bytes
of its two service events. Last, in this process and without ROS traffic, what the node's
recorder spends per call before the response can go out and after it, in each mode, beside
the evaluation's own computation.

    .venv/bin/python bench/bench_recording.py                 # 4 cycles of 100 requests
    .venv/bin/python bench/bench_recording.py --cycles 2 --requests 50 --states off message

Loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on its own ROS_DOMAIN_ID; the logs
go to a temporary folder (the disk that 'fsync' waits for). Figures go to stdout and to
bench/results/bench_recording.json.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'bench'))

from bench_service import fc_values, machine, percentile  # noqa: E402

TARGET = '/bench_rec/randvib'
REQUEST = dict(node_id=8, direction='x', mass_ratio=0.001)
STATES = ('off', 'chunk', 'message', 'fsync')
"""Recording off, then each `log_flush` mode."""


def set_parameter(node, executor, name: str, value: str) -> None:
    """Set one of the node's string parameters and wait for the answer."""
    from randvib_ros.node.client import set_parameters

    result = set_parameters(node, executor, TARGET, {name: value}, timeout_s=30.0)[name]
    if not result.successful:
        raise SystemExit(f'bench: {name} {value!r} refused: {result.reason}')


def logged_bytes(paths: list[str]) -> dict:
    """Evaluations in the logs at `paths`, bytes on disk and CDR bytes per evaluation [B]."""
    from randvib_ros.recording.reader import LogReader

    evaluations, disk, cdr = 0.0, 0, 0
    for path in paths:
        for message in LogReader(path).messages():
            if message.topic.endswith('/_service_event'):
                cdr += len(message.data)
                evaluations += 0.5
        disk += os.path.getsize(path)
    return {'evaluations': int(evaluations), 'files': len(paths),
            'bytes_on_disk_per_evaluation': disk / evaluations,
            'cdr_bytes_per_evaluation': cdr / evaluations, 'compression_ratio': cdr / disk}


def recorder_cost(modes: list[str], calls: int, folder: str) -> dict:
    """
    In this process, without ROS traffic: what the node's recorder spends per evaluate call.

    Per mode, the time spent in the service callback (before the response can go out) and in
    the drain after it, against the evaluation's own computation, each median [ms].
    """
    import warnings

    from randvib_interfaces.srv import EvaluateComponent

    from randvib_ros.core.analysis import evaluate_component
    from randvib_ros.core.placement import PlacementSpec
    from randvib_ros.core.requests import ComponentSpec
    from randvib_ros.io.models import load_model
    from randvib_ros.io.psd_files import resolve_psd
    from randvib_ros.messages.convert import response_from_load
    from randvib_ros.node.recorder import NodeRecorder, RecordingConfig
    from randvib_ros.recording.schema import make_topic, ros_type_name

    model, psd = load_model('builtin:paper_truss'), resolve_psd('paper')
    requests, computed = [], []
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        for fc in fc_values(calls):
            started = time.perf_counter()
            load = evaluate_component(model, psd, PlacementSpec(node_id=8, direction='x'),
                                      ComponentSpec(fc_hz=fc, mu=0.001))
            computed.append(time.perf_counter() - started)
            requests.append((EvaluateComponent.Request(hard_mounted_frequency=fc, **REQUEST),
                             response_from_load(load)))
    topic = '/randvib/evaluate_component/_service_event'
    out = {'evaluation_ms': 1e3 * percentile(computed, 50)}
    for mode in modes:
        recorder = NodeRecorder(print, EvaluateComponent, topic)
        recorder.start(RecordingConfig(os.path.join(folder, f'in_process_{mode}.mcap'),
                                       flush=mode),
                       [make_topic(topic, ros_type_name(EvaluateComponent.Event))])
        before, after = [], []
        for request, response in requests:
            started = time.perf_counter()
            recorder.evaluation(request, response, time.time_ns(), time.time_ns())
            sent = time.perf_counter()
            recorder.drain()
            before.append(sent - started)
            after.append(time.perf_counter() - sent)
        recorder.stop()
        out[mode] = {'before_response_ms': 1e3 * percentile(before, 50),
                     'after_response_ms': 1e3 * percentile(after, 50)}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--cycles', type=int, default=4, help='blocks of each state')
    parser.add_argument('--requests', type=int, default=100, help='requests per block')
    parser.add_argument('--states', nargs='+', choices=STATES, default=list(STATES),
                        help="states to compare ('off' is always measured)")
    args = parser.parse_args()
    states = ['off'] + [s for s in args.states if s != 'off']
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)

    from randvib_interfaces.srv import EvaluateComponent
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from randvib_ros.node.client import call_with_resends, client_qos

    folder = tempfile.mkdtemp(prefix='bench_recording_')
    server = subprocess.Popen(
        [sys.executable, '-m', 'randvib_ros.node.server', '--ros-args', '-r', '__ns:=/bench_rec'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
        env={**os.environ, 'PYTHONPATH': ROOT})
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = Node('bench_recording_client', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    client = node.create_client(EvaluateComponent, f'{TARGET}/evaluate_component',
                                qos_profile=client_qos())
    latencies = {state: [] for state in states}
    logs = {state: [] for state in states if state != 'off'}
    try:
        if not client.wait_for_service(timeout_sec=60):
            raise SystemExit('bench: evaluate service not available')
        fcs = fc_values(args.requests)

        def block() -> list[float]:
            times = []
            for fc in fcs:
                started = time.perf_counter()
                response = call_with_resends(executor, client, EvaluateComponent.Request(
                    hard_mounted_frequency=fc, **REQUEST), timeout_s=60.0)
                times.append(time.perf_counter() - started)
                if not response.success:
                    raise SystemExit(f'bench: refused: {response.message}')
            return times

        block()                                               # warm-up, not recorded
        for cycle in range(args.cycles):
            for k in range(len(states)):
                state = states[(cycle + k) % len(states)]
                if state != 'off':
                    logs[state].append(os.path.join(folder, f'{state}_{cycle}.mcap'))
                    set_parameter(node, executor, 'log_flush', state)
                    set_parameter(node, executor, 'log_path', logs[state][-1])
                latencies[state] += block()
                if state != 'off':
                    set_parameter(node, executor, 'log_path', '')     # closes the file
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        server.send_signal(signal.SIGINT)
        server.wait(timeout=30)

    stats = {}
    for state, values in latencies.items():
        stats[state] = {'requests': len(values),
                        'p50_ms': 1e3 * percentile(values, 50),
                        'p99_ms': 1e3 * percentile(values, 99),
                        'mean_ms': 1e3 * sum(values) / len(values)}
    results = {
        'machine': machine(),
        'log_folder': folder,
        'latency': stats,
        'ratio_to_off': {state: {key: stats[state][key] / stats['off'][key]
                                 for key in ('p50_ms', 'p99_ms', 'mean_ms')}
                         for state in states if state != 'off'},
        'logged': {state: logged_bytes(paths) for state, paths in logs.items()},
        'in_process': recorder_cost([s for s in states if s != 'off'], args.requests, folder),
    }
    m = results['machine']
    print(f'machine: {m["cpu"]}, {m["cpus"]} CPUs, load {m["load_average"][0]:.2f}, '
          f'{m["rmw"]}; logs in {folder}')
    for state in states:
        s = stats[state]
        line = (f'{state:>7}: {s["requests"]} requests, p50 {s["p50_ms"]:.2f} ms, '
                f'p99 {s["p99_ms"]:.2f} ms, mean {s["mean_ms"]:.2f} ms')
        if state != 'off':
            r, log = results['ratio_to_off'][state], results['logged'][state]
            line += (f'; to off: p50 {r["p50_ms"]:.2f}x, p99 {r["p99_ms"]:.2f}x, mean '
                     f'{r["mean_ms"]:.2f}x; {log["bytes_on_disk_per_evaluation"]:.0f} B on disk'
                     f' per evaluation ({log["cdr_bytes_per_evaluation"]:.0f} B of CDR, '
                     f'{log["compression_ratio"]:.2f}x)')
        print(line)
    cost = results['in_process']
    print(f'in process, per call (median): the evaluation {cost["evaluation_ms"]:.3f} ms; the '
          'recorder ' + ', '.join(
              f'{mode} {cost[mode]["before_response_ms"]:.3f} ms before the response + '
              f'{cost[mode]["after_response_ms"]:.3f} ms after'
              for mode in states if mode != 'off'))
    os.makedirs(os.path.join(ROOT, 'bench', 'results'), exist_ok=True)
    with open(os.path.join(ROOT, 'bench', 'results', 'bench_recording.json'), 'w') as handle:
        json.dump(results, handle, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
