"""
Soak: many concurrent clients call the evaluate service of a node process on loopback.

Starts ``randvib_node`` as a subprocess (namespace ``/soak``), then ``--clients`` client
processes of ``--clients-per-process`` service clients each, which send their share of
``--calls`` evaluate requests back to back (each client sends its next request as soon as its
previous answer arrives, f_c and mu varied per call), optionally beside ``--stress`` busy-loop
processes. The clients use `randvib_ros.client.client_qos()` or, with ``--qos default``,
rclpy's default client QoS, to show what that default loses. Every request
must come back ``success: true`` with a finite sigma within ``--timeout`` seconds; anything
else counts as a failed call (requests are not resent, so a lost one counts). Meanwhile the
node's resident memory (VmRSS from /proc) is sampled against the number of calls answered.

Reported: failed calls, latency percentiles (overall, and over each client's first and last
tenth of calls), throughput, RSS at start (node idle, before the first call), after the
warm-up (`--warmup` of the calls) and at the end, the least-squares slope of RSS against
calls after the warm-up [kB per 1000 calls], and the node's exit status after SIGINT.
Memory is flat when the growth after the warm-up is within the noise of the samples (the
slope times the calls is small next to the samples' spread).

Usage::

    python bench/bench_soak.py                      # 1e5 calls, 4 clients
    python bench/bench_soak.py --calls 1000000      # the long soak
    python bench/bench_soak.py --calls 7680 --clients 4 --clients-per-process 16 --stress 2 \
        --timeout 20 [--qos default]                # 64 clients under CPU stress
    python bench/bench_soak.py --calls 1000 --json out.json

Loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); ROS_DOMAIN_ID is kept if set, else
derived from the pid.
"""

from __future__ import annotations

import argparse
import array
import json
import math
import multiprocessing
import os
from pathlib import Path
import platform
import signal
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
NAMESPACE = '/soak'


def ros_environment() -> dict:
    """This process's environment for ROS on loopback, with the source tree importable."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.setdefault('ROS_DOMAIN_ID', str(101 + os.getpid() % 100))
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(ROOT), env.get('PYTHONPATH', '')) if p)
    return env


def rss_kb(pid: int) -> int:
    """Resident set size of process `pid` [kB] (VmRSS)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise RuntimeError(f'no VmRSS for pid {pid}')


def busy_loop(stop) -> None:
    """A process that keeps one core busy until `stop` is set (the CPU stress of a run)."""
    while not stop.is_set():
        sum(range(10_000))


def client_main(index: int, calls: int, per_process: int, qos: str, timeout_s: float, ready,
                go, done_counter, results):
    """
    One client process: `per_process` service clients on one node, `calls` requests in all.

    Each client has one request in flight at a time and sends its next one as soon as its
    answer arrives, so `per_process` requests are in flight at once.
    """
    from randvib_interfaces.srv import EvaluateComponent
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from randvib_ros.node.client import client_qos

    context = Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f'soak_client_{index}', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    extra = {'qos_profile': client_qos()} if qos == 'client' else {}
    clients = [node.create_client(EvaluateComponent, f'{NAMESPACE}/randvib/evaluate_component',
                                  **extra) for _ in range(per_process)]
    latencies = array.array('d')
    failures: list[str] = []

    def request(k: int):
        return EvaluateComponent.Request(
            node_id=8, direction='x', hard_mounted_frequency=20.0 + (k * 7 + index) % 480,
            mass_ratio=0.001 * (1 + k % 50))

    try:
        for client in clients:
            if not client.wait_for_service(timeout_sec=30.0):
                raise RuntimeError('no evaluate service after 30 s')
            # One request first, so that discovery of the reply path is done before timing.
            warm = client.call_async(request(0))
            executor.spin_until_future_complete(warm, timeout_sec=30.0)
        ready.release()
        go.wait()
        sent = 0
        in_flight = {}                     # client index -> (call number, future, start time)

        def send(slot: int) -> None:
            nonlocal sent
            in_flight[slot] = (sent, clients[slot].call_async(request(sent)),
                               time.perf_counter())
            sent += 1

        for slot in range(min(per_process, calls)):
            send(slot)
        while in_flight:
            executor.spin_once(timeout_sec=0.05)
            now = time.perf_counter()
            for slot, (k, future, started) in list(in_flight.items()):
                if future.done():
                    response = future.result()
                    if not (response.success and math.isfinite(response.sigma_g)):
                        failures.append(f'call {k}: success={response.success} '
                                        f'message={response.message!r}')
                elif now - started > timeout_s:
                    failures.append(f'no answer in {timeout_s} s (call {k})')
                    clients[slot].remove_pending_request(future)
                else:
                    continue
                latencies.append(now - started)
                del in_flight[slot]
                with done_counter.get_lock():
                    done_counter.value += 1
                if sent < calls:
                    send(slot)
    except Exception as exc:                     # reported, then the parent fails the run
        failures.append(f'client {index}: {type(exc).__name__}: {exc}')
        ready.release()
    finally:
        results.put((index, latencies.tobytes(), failures))
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def percentile(values, q: float) -> float:
    """Nearest-rank percentile of `values` (q in 0..100)."""
    ordered = sorted(values)
    if not ordered:
        return math.nan
    rank = max(1, math.ceil(q / 100 * len(ordered)))
    return ordered[rank - 1]


def slope(xs, ys) -> float:
    """Least-squares slope of ys against xs."""
    n = len(xs)
    if n < 2:
        return math.nan
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx else math.nan


def run(calls: int, clients: int, timeout_s: float, warmup: float, sample_s: float,
        log_path: Path, per_process: int = 1, qos: str = 'client', stress: int = 0) -> dict:
    """Run one soak; the figures as a dict."""
    env = ros_environment()
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
                                           'AMENT_PREFIX_PATH', 'PYTHONPATH')})
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    with open(log_path, 'w') as log:
        node = subprocess.Popen(
            [sys.executable, '-m', 'randvib_ros.node.server', '--ros-args', '-r',
             f'__ns:={NAMESPACE}'], stdout=log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, env=env, cwd=ROOT)
    spawn = multiprocessing.get_context('spawn')
    ready, go = spawn.Semaphore(0), spawn.Event()
    done, results = spawn.Value('l', 0), spawn.Queue()
    shares = [calls // clients + (1 if k < calls % clients else 0) for k in range(clients)]
    workers = [spawn.Process(target=client_main,
                             args=(k, shares[k], per_process, qos, timeout_s, ready, go, done,
                                   results))
               for k in range(clients)]
    stop_stress = spawn.Event()
    stressors = [spawn.Process(target=busy_loop, args=(stop_stress,)) for _ in range(stress)]
    samples: list[tuple[float, int, int]] = []
    outcome: dict = {}
    try:
        for worker in workers:
            worker.start()
        for _ in workers:
            if not ready.acquire(timeout=120):
                raise RuntimeError('a client did not get ready in 120 s')
        for stressor in stressors:
            stressor.start()
        rss_start = rss_kb(node.pid)
        started = time.monotonic()
        samples.append((0.0, 0, rss_start))
        go.set()
        while any(w.is_alive() for w in workers) and done.value < calls:
            time.sleep(sample_s)
            if node.poll() is not None:
                raise RuntimeError(f'node exited with {node.returncode} during the soak')
            samples.append((time.monotonic() - started, done.value, rss_kb(node.pid)))
        collected = [results.get(timeout=60) for _ in workers]
        wall = time.monotonic() - started
        samples.append((wall, done.value, rss_kb(node.pid)))
        for worker in workers:
            worker.join(timeout=30)
        latencies, first, last = [], [], []      # all calls; each client's first, last tenth
        failures = []
        for _, data, failed in collected:
            part = array.array('d')
            part.frombytes(data)
            latencies.extend(part)
            tenth = max(1, len(part) // 10)
            first.extend(part[:tenth])
            last.extend(part[-tenth:])
            failures.extend(failed)
        after = [s for s in samples if s[1] >= warmup * calls]
        rss_warm = after[0][2] if after else samples[-1][2]
        fit = slope([s[1] for s in after], [s[2] for s in after])
        residual = [s[2] - rss_warm - fit * (s[1] - after[0][1]) for s in after] if after else []
        outcome = {
            'calls': len(latencies),
            'clients': clients,
            'clients_per_process': per_process,
            'client_qos': qos,
            'stress_processes': stress,
            'failed_calls': len(failures),
            'first_failures': failures[:5],
            'wall_s': wall,
            'calls_per_s': len(latencies) / wall if wall else math.nan,
            'latency_ms': {name: 1e3 * percentile(latencies, q) for name, q in
                           (('p50', 50), ('p90', 90), ('p99', 99), ('p99.9', 99.9),
                            ('max', 100))},
            'latency_ms_first_tenth': {name: 1e3 * percentile(first, q) for name, q in
                                       (('p50', 50), ('p99', 99))},
            'latency_ms_last_tenth': {name: 1e3 * percentile(last, q) for name, q in
                                      (('p50', 50), ('p99', 99))},
            'rss_kb': {'start': rss_start, 'after_warmup': rss_warm, 'end': samples[-1][2],
                       'max': max(s[2] for s in samples)},
            'rss_slope_kb_per_1000_calls': 1000 * fit,
            'rss_growth_after_warmup_kb': samples[-1][2] - rss_warm,
            'rss_fit_residual_spread_kb': (max(residual) - min(residual)) if residual else 0,
            'warmup_fraction': warmup,
            'samples': [{'t_s': round(t, 2), 'calls': c, 'rss_kb': r} for t, c, r in samples],
        }
    finally:
        go.set()
        stop_stress.set()
        for stressor in stressors:
            stressor.join(timeout=5)
        for worker in workers:
            if worker.is_alive():
                worker.join(timeout=5)
            if worker.is_alive():
                worker.terminate()
        outcome['node_exit_status'] = stop_node(node)
    return outcome


def stop_node(node: subprocess.Popen) -> int:
    """Stop a node process with SIGINT (SIGKILL after 20 s); its exit status."""
    if node.poll() is None:
        node.send_signal(signal.SIGINT)
    try:
        return node.wait(timeout=20)
    except subprocess.TimeoutExpired:
        node.kill()
        return node.wait()


def machine() -> dict:
    """What the figures were measured on."""
    cpu = next((line.split(':', 1)[1].strip() for line in
                Path('/proc/cpuinfo').read_text().splitlines()
                if line.startswith('model name')), platform.processor())
    return {'cpu': cpu, 'cpus': len(os.sched_getaffinity(0)), 'load_average': os.getloadavg(),
            'python': platform.python_version(), 'system': platform.platform()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--calls', type=int, default=100_000)
    parser.add_argument('--clients', type=int, default=4, help='client processes')
    parser.add_argument('--clients-per-process', type=int, default=1,
                        help='service clients in each client process, each with a call in '
                             'flight')
    parser.add_argument('--qos', choices=('client', 'default'), default='client',
                        help="the clients' QoS: randvib_ros.client.client_qos() or rclpy's "
                             'default (keep last 10)')
    parser.add_argument('--stress', type=int, default=0,
                        help='busy-loop processes running beside the node and the clients')
    parser.add_argument('--timeout', type=float, default=30.0,
                        help='seconds one call may take before it counts as failed')
    parser.add_argument('--warmup', type=float, default=0.1,
                        help='fraction of the calls before the memory trend is measured')
    parser.add_argument('--sample', type=float, default=1.0, help='RSS sampling period [s]')
    parser.add_argument('--json', type=Path, default=ROOT / 'bench/results/bench_soak.json')
    parser.add_argument('--log', type=Path, default=Path('/tmp/bench_soak_node.log'))
    args = parser.parse_args(argv)
    outcome = run(args.calls, args.clients, args.timeout, args.warmup, args.sample, args.log,
                  args.clients_per_process, args.qos, args.stress)
    outcome['machine'] = machine()
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(outcome, indent=2) + '\n')
    rss, lat = outcome['rss_kb'], outcome['latency_ms']
    print(f"{outcome['calls']} calls from {outcome['clients']} x "
          f"{outcome['clients_per_process']} clients ({outcome['client_qos']} QoS, "
          f"{outcome['stress_processes']} busy-loop processes) in "
          f"{outcome['wall_s']:.1f} s ({outcome['calls_per_s']:.0f}/s), "
          f"{outcome['failed_calls']} failed; latency p50 {lat['p50']:.2f} ms, "
          f"p99 {lat['p99']:.2f} ms, max {lat['max']:.1f} ms")
    head, tail = outcome['latency_ms_first_tenth'], outcome['latency_ms_last_tenth']
    print(f"latency of the first tenth of the calls p50 {head['p50']:.2f} ms, p99 "
          f"{head['p99']:.2f} ms; of the last tenth p50 {tail['p50']:.2f} ms, p99 "
          f"{tail['p99']:.2f} ms")
    print(f"node RSS start {rss['start']} kB, after warm-up {rss['after_warmup']} kB, "
          f"end {rss['end']} kB (max {rss['max']}); slope after warm-up "
          f"{outcome['rss_slope_kb_per_1000_calls']:.2f} kB per 1000 calls, residual spread "
          f"{outcome['rss_fit_residual_spread_kb']} kB; node exit "
          f"{outcome['node_exit_status']}")
    for failure in outcome['first_failures']:
        print(f'  failure: {failure}')
    return 0 if outcome['failed_calls'] == 0 and outcome['node_exit_status'] == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
