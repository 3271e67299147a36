"""
Benchmark: the cost of MCAP recording on the evaluate service, and the bytes it logs.

One `randvib` node process; this process calls its evaluate service back to back (f_c
varied per request) in alternating blocks with recording off and on (the `log_path`
parameter set between blocks, each block to its own file), so both states see the same
machine load. Reports the round-trip latency p50/p99 per state and their ratios
(target: on/off <= 1.1), then the bytes logged per evaluation: file size on disk (zstd
chunks, summary included) and the CDR bytes of its two service events.

    .venv/bin/python bench/bench_recording.py                 # 8 blocks of 100 requests
    .venv/bin/python bench/bench_recording.py --blocks 4 --requests 50

Loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on its own ROS_DOMAIN_ID.
Figures go to stdout and to bench/results/bench_recording.json.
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


def set_log_path(node, executor, value: str) -> None:
    """Set the node's log_path parameter and wait for the answer."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    from randvib_ros.node.client import client_qos

    client = node.create_client(SetParameters, f'{TARGET}/set_parameters',
                                qos_profile=client_qos())
    if not client.wait_for_service(timeout_sec=30):
        raise SystemExit('bench: no parameter service')
    future = client.call_async(SetParameters.Request(parameters=[Parameter(
        name='log_path', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                              string_value=value))]))
    executor.spin_until_future_complete(future, timeout_sec=30)
    if not future.done() or not future.result().results[0].successful:
        raise SystemExit(f'bench: log_path {value!r} refused')
    node.destroy_client(client)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--blocks', type=int, default=8, help='alternating blocks (even)')
    parser.add_argument('--requests', type=int, default=100, help='requests per block')
    args = parser.parse_args()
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
    from randvib_ros.recording.reader import LogReader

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
        latencies = {'off': [], 'on': []}
        logs = []
        for k in range(args.blocks):
            state = 'on' if k % 2 else 'off'
            if state == 'on':
                logs.append(os.path.join(folder, f'block_{k}.mcap'))
                set_log_path(node, executor, logs[-1])
            latencies[state] += block()
            if state == 'on':
                set_log_path(node, executor, '')              # closes the file
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        server.send_signal(signal.SIGINT)
        server.wait(timeout=30)

    evaluations, disk, cdr = 0, 0, 0
    for path in logs:
        reader = LogReader(path)
        for message in reader.messages():
            if message.topic.endswith('/_service_event'):
                cdr += len(message.data)
                evaluations += 0.5
        disk += os.path.getsize(path)
    stats = {}
    for state, values in latencies.items():
        stats[state] = {'requests': len(values),
                        'p50_ms': 1e3 * percentile(values, 50),
                        'p99_ms': 1e3 * percentile(values, 99),
                        'mean_ms': 1e3 * sum(values) / len(values)}
    results = {
        'machine': machine(),
        'latency': stats,
        'ratio_on_over_off': {key: stats['on'][key] / stats['off'][key]
                              for key in ('p50_ms', 'p99_ms', 'mean_ms')},
        'logged': {'evaluations': int(evaluations), 'files': len(logs),
                   'bytes_on_disk_per_evaluation': disk / evaluations,
                   'cdr_bytes_per_evaluation': cdr / evaluations,
                   'compression_ratio': cdr / disk},
    }
    m, r, log = results['machine'], results['ratio_on_over_off'], results['logged']
    print(f'machine: {m["cpu"]}, {m["cpus"]} CPUs, load {m["load_average"][0]:.2f}, '
          f'{m["rmw"]}')
    for state in ('off', 'on'):
        s = stats[state]
        print(f'recording {state:>3}: {s["requests"]} requests, p50 {s["p50_ms"]:.2f} ms, '
              f'p99 {s["p99_ms"]:.2f} ms, mean {s["mean_ms"]:.2f} ms')
    print(f'on/off ratio: p50 {r["p50_ms"]:.3f}x, p99 {r["p99_ms"]:.3f}x, mean '
          f'{r["mean_ms"]:.3f}x (target <= 1.1x)')
    print(f'logged: {log["bytes_on_disk_per_evaluation"]:.0f} B on disk per evaluation '
          f'({log["cdr_bytes_per_evaluation"]:.0f} B of CDR in its two events, zstd '
          f'{log["compression_ratio"]:.2f}x), {log["evaluations"]} evaluations in '
          f'{log["files"]} files')
    os.makedirs(os.path.join(ROOT, 'bench', 'results'), exist_ok=True)
    with open(os.path.join(ROOT, 'bench', 'results', 'bench_recording.json'), 'w') as handle:
        json.dump(results, handle, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
