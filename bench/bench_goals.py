"""
Bursts of sweep goals: how many of N goals sent at once get an answer, by client QoS.

Starts ``randvib_node`` as a subprocess (namespace ``/goals``); then, for each client QoS
(rclpy's default action client QoS, keep last 10, and `randvib_ros.client.action_client_qos()`),
one action client sends ``--goals`` small sweep goals (one f_c x one mu each) at once, without
spinning in between, and waits up to ``--timeout`` seconds for every goal response and, for the
accepted ones, every result. A goal counts as answered when its goal response came (accepted,
or rejected) and, if accepted, its result came (succeeded, or aborted with the reason).

Usage::

    python bench/bench_goals.py                     # 200 goals, both QoS
    python bench/bench_goals.py --goals 100 --qos client --json out.json

Exit status 1 when a goal sent with the project's QoS was left unanswered.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))

from bench_soak import machine, ros_environment, stop_node  # noqa: E402

TARGET = '/goals/randvib'


def burst(node, executor, goals: int, qos: str, timeout_s: float) -> dict:
    """Send `goals` goals at once from one action client; what came back."""
    from action_msgs.msg import GoalStatus
    from randvib_interfaces.action import Sweep
    from rclpy.action import ActionClient

    from randvib_ros.node.client import action_client_qos, resolve_name

    kwargs = action_client_qos() if qos == 'client' else {}
    client = ActionClient(node, Sweep, resolve_name(TARGET, 'sweep'), **kwargs)
    try:
        if not client.wait_for_server(timeout_sec=60):
            raise SystemExit('bench: no sweep action server')
        started = time.monotonic()
        sent = [client.send_goal_async(Sweep.Goal(node_id=8, direction='x',
                                                  fc_hz=[50.0 + k], mu=[0.01]))
                for k in range(goals)]
        deadline = started + timeout_s
        results = {}
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            for k, future in enumerate(sent):
                if k not in results and future.done() and future.result().accepted:
                    results[k] = future.result().get_result_async()
            if all(f.done() for f in sent) and all(r.done() for r in results.values()):
                break
        wall = time.monotonic() - started
        responded = [f for f in sent if f.done()]
        accepted = [k for k, f in enumerate(sent) if f.done() and f.result().accepted]
        ended = {k: r.result() for k, r in results.items() if r.done()}
        statuses = [a.status for a in ended.values()]
        return {
            'qos': qos, 'goals': goals,
            'goal_responses': len(responded),
            'accepted': len(accepted),
            'rejected': len(responded) - len(accepted),
            'results': len(ended),
            'succeeded': statuses.count(GoalStatus.STATUS_SUCCEEDED),
            'aborted_with_reason': sum(1 for a in ended.values()
                                       if a.status == GoalStatus.STATUS_ABORTED
                                       and a.result.message),
            'unanswered': goals - (len(responded) - len(accepted)) - len(ended),
            'wall_s': wall,
        }
    finally:
        client.destroy()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--goals', type=int, default=200)
    parser.add_argument('--qos', choices=('both', 'client', 'default'), default='both')
    parser.add_argument('--timeout', type=float, default=60.0,
                        help='seconds to wait for every answer of one burst')
    parser.add_argument('--json', type=Path, default=ROOT / 'bench/results/bench_goals.json')
    args = parser.parse_args(argv)
    env = ros_environment()
    os.environ.update(env)

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    server = subprocess.Popen(
        [sys.executable, '-m', 'randvib_ros.node.server', '--ros-args', '-r', '__ns:=/goals'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT, env=env)
    outcome = {'bursts': []}
    try:
        for qos in ('default', 'client') if args.qos == 'both' else (args.qos,):
            context = Context()
            rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
            node = rclpy.create_node(f'bench_goals_{qos}', context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            try:
                figures = burst(node, executor, args.goals, qos, args.timeout)
            finally:
                executor.shutdown()
                node.destroy_node()
                context.try_shutdown()
            outcome['bursts'].append(figures)
            print(f"{qos:>7} QoS: {figures['goals']} goals at once: "
                  f"{figures['goal_responses']} goal responses ({figures['accepted']} "
                  f"accepted, {figures['rejected']} rejected), {figures['succeeded']} "
                  f"succeeded, {figures['aborted_with_reason']} aborted with a reason, "
                  f"{figures['unanswered']} unanswered, in {figures['wall_s']:.1f} s")
    finally:
        outcome['node_exit_status'] = stop_node(server)
    outcome['machine'] = machine()
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(outcome, indent=2) + '\n')
    ours = [b for b in outcome['bursts'] if b['qos'] == 'client']
    return 1 if any(b['unanswered'] for b in ours) or outcome['node_exit_status'] else 0


if __name__ == '__main__':
    sys.exit(main())
