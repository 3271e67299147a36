"""Load: concurrent client processes call a node process on loopback for a bounded run.

The CI versions of `bench/bench_soak.py` (which they run): 1000 evaluate calls from 6 client
processes, back to back; and 64 clients (4 processes of 16, each with a call in flight) with
`client_qos()` beside a busy-loop process, the case where rclpy's default client QoS loses
replies. Zero failed calls (no timeouts, no refusals, finite sigma; nothing is resent), the
node still alive and exiting 0 on SIGINT, and its memory bounded. The figures (p50/p99
latency, throughput, node RSS at start and end) are reported as a `LoadReport` warning, shown
in the warnings summary of a plain ``pytest -q`` run, and as test properties.
"""

import json
import os
import subprocess
import sys
import warnings

import pytest
from ros_support import ROOT, child_env

CALLS = 1000
CLIENTS = 6


class LoadReport(UserWarning):
    """Figures of the load test (shown in pytest's warnings summary)."""


@pytest.mark.parametrize('calls, processes, per_process, stress', [
    (CALLS, CLIENTS, 1, 0), (1280, 4, 16, 1)], ids=['6-clients', '64-clients-stressed'])
def test_concurrent_clients_no_failed_call(tmp_path, record_property, calls, processes,
                                           per_process, stress):
    out = tmp_path / 'load.json'
    env = {**child_env(), 'ROS_DOMAIN_ID': str(151 + os.getpid() % 80)}
    run = subprocess.run([sys.executable, str(ROOT / 'bench/bench_soak.py'), '--calls',
                          str(calls), '--clients', str(processes), '--clients-per-process',
                          str(per_process), '--stress', str(stress), '--sample', '0.25',
                          '--timeout', '30', '--json', str(out), '--log',
                          str(tmp_path / 'node.log')],
                         capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    figures = json.loads(out.read_text())
    assert figures['calls'] == calls and figures['failed_calls'] == 0, figures['first_failures']
    assert figures['client_qos'] == 'client'
    clients = processes * per_process
    assert figures['node_exit_status'] == 0
    rss = figures['rss_kb']
    assert rss['end'] < rss['start'] + 100_000, rss         # no runaway growth in 1000 calls
    latency = figures['latency_ms']
    head, tail = figures['latency_ms_first_tenth'], figures['latency_ms_last_tenth']
    for name in ('calls_per_s', 'wall_s'):
        record_property(name, figures[name])
    record_property('latency_p99_ms', latency['p99'])
    record_property('latency_p99_first_tenth_ms', head['p99'])
    record_property('latency_p99_last_tenth_ms', tail['p99'])
    record_property('rss_start_kb', rss['start'])
    record_property('rss_end_kb', rss['end'])
    warnings.warn(LoadReport(
        f"load: {figures['calls']} calls from {clients} clients ({stress} busy loops), "
        f"{figures['failed_calls']} failed, {figures['calls_per_s']:.0f} calls/s; latency "
        f"p50 {latency['p50']:.1f} ms, p99 {latency['p99']:.1f} ms, max {latency['max']:.0f} "
        f"ms (p99 {head['p99']:.1f} ms over the first tenth of the calls, {tail['p99']:.1f} ms "
        f"over the last); node RSS start {rss['start'] / 1024:.1f} MiB, end "
        f"{rss['end'] / 1024:.1f} MiB"),
        stacklevel=1)


def test_a_burst_of_200_goals_is_all_answered(tmp_path):
    """200 sweep goals sent at once by one client with `action_client_qos()`: each answered."""
    out = tmp_path / 'goals.json'
    env = {**child_env(), 'ROS_DOMAIN_ID': str(151 + os.getpid() % 80)}
    run = subprocess.run([sys.executable, str(ROOT / 'bench/bench_goals.py'), '--goals', '200',
                          '--qos', 'client', '--timeout', '120', '--json', str(out)],
                         capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    (burst,) = json.loads(out.read_text())['bursts']
    assert burst['goal_responses'] == 200 and burst['unanswered'] == 0, burst
    assert burst['succeeded'] + burst['aborted_with_reason'] == burst['accepted'], burst
