"""
`randvib ros call|sweep|echo|interface|launch`: what the `ros2` command would do.

Registered in `randvib_ros.cli.COMMAND_MODULES`. Importing this module loads neither rclpy
nor the interface types: each command imports what it needs when it runs.
"""

from __future__ import annotations

from randvib_ros.core.coupled import method_list
from randvib_ros.core.units import DIRECTIONS

DEFAULT_TARGET = '/randvib'
"""Fully qualified name of the node the client tools talk to."""

EXIT_FAILED = 1
"""A ROS failure: service or action server not available, timeout, aborted goal."""

EXIT_INTERRUPTED = 130
"""Stopped by Ctrl-C (a sweep is cancelled on the node first)."""

EXIT_TERMINATED = 143
"""Stopped by SIGTERM (128 + 15; a sweep is cancelled on the node first)."""


def _add_target(parser) -> None:
    parser.add_argument('--target', default=DEFAULT_TARGET,
                        help=f'node to talk to, with its namespace (default {DEFAULT_TARGET})')
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='seconds to wait for the node and for its answer (default 10)')


def _add_request(parser, many: bool) -> None:
    parser.add_argument('--node', type=int, required=True, help='node carrying the component')
    parser.add_argument('--direction', default='x', choices=DIRECTIONS,
                        help='component direction (default x)')
    parser.add_argument('--excitation', default='',
                        help="base input: x, y, z, 'xyz' or 'ax,ay,az' (default: --direction)")
    parser.add_argument('--damping', type=float, default=0.0,
                        help="damping ratio [-] (default: the node's damping_ratio)")
    parser.add_argument('--modes', default='',
                        help="'all', 'auto' or '1-5,7' (default: the node's modes)")
    parser.add_argument('--method', default='',
                        help=f"{method_list()} (default: the node's method)")
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    if many:
        parser.add_argument('--fc', required=True,
                            help="hard-mounted frequencies [Hz]: 'a,b,c' or 'START:STOP:N' "
                                 'log-spaced')
        parser.add_argument('--mu', required=True, help="mass ratios [-]: 'a,b,c'")
    else:
        parser.add_argument('--fc', type=float, required=True,
                            help='hard-mounted frequency f_c [Hz]')
        mass = parser.add_mutually_exclusive_group(required=True)
        mass.add_argument('--mass', type=float, default=0.0, help='component mass [kg]')
        mass.add_argument('--mu', type=float, default=0.0,
                          help='mass ratio to the structure [-]')
        parser.add_argument('--no-arrays', action='store_true',
                            help='leave the frequency axis and PSD arrays out of the output')


def register(subparsers) -> None:
    """Add the `ros` command group to the `randvib` parser."""
    ros = subparsers.add_parser('ros', help='talk to randvib nodes (what the ros2 command does)')
    sub = ros.add_subparsers(dest='ros_command', required=True,
                             parser_class=type(ros))

    call = sub.add_parser('call', help='call ~/evaluate_component and print the response '
                          '(ros2 service call)')
    _add_target(call)
    _add_request(call, many=False)
    call.set_defaults(func=_run('tools', 'run_call'))

    sweep = sub.add_parser('sweep', help='run a sweep through the ~/sweep action with a '
                           'progress bar (ros2 action send_goal --feedback)')
    _add_target(sweep)
    _add_request(sweep, many=True)
    sweep.add_argument('--plot', metavar='FILE.png',
                       help='draw sigma against f_c per mu, Miles and the envelope to a PNG')
    sweep.set_defaults(func=_run('tools', 'run_sweep'))

    echo = sub.add_parser('echo', help='print messages of ~/sweep_results or ~/model_info '
                          '(ros2 topic echo)')
    echo.add_argument('topic', help="'sweep_results', 'model_info' or a full topic name "
                      "ending in one of them")
    echo.add_argument('--target', default=DEFAULT_TARGET,
                      help=f'node whose topic to echo (default {DEFAULT_TARGET})')
    echo.add_argument('--once', action='store_true', help='exit after the first message')
    echo.add_argument('--timeout', type=float, default=None,
                      help='with --once: seconds to wait before giving up (default: forever)')
    echo.add_argument('--json', action='store_true', help='one JSON object per message')
    echo.set_defaults(func=_run('tools', 'run_echo'))

    interface = sub.add_parser('interface', help='show interface definitions '
                               '(ros2 interface show|list)')
    isub = interface.add_subparsers(dest='interface_command', required=True,
                                    parser_class=type(ros))
    show = isub.add_parser('show', help='print a .msg/.srv/.action definition')
    show.add_argument('type', help='e.g. randvib_interfaces/srv/EvaluateComponent')
    show.add_argument('--no-expand', action='store_true',
                      help='print the file as it is, without nested definitions')
    show.set_defaults(func=_run('interfaces', 'run_show'))
    listing = isub.add_parser('list', help='list the installed interface types')
    listing.add_argument('package', nargs='?', default='',
                         help='only this package (e.g. randvib_interfaces)')
    listing.set_defaults(func=_run('interfaces', 'run_list'))

    launch = sub.add_parser('launch', help='start the nodes of a launch YAML file and stop '
                            'them on Ctrl-C (ros2 launch)')
    launch.add_argument('file', help='launch file (the ros2 launch YAML format)')
    launch.set_defaults(func=_run('launch', 'run_launch'))


def _run(module: str, function: str):
    """A command function that imports `randvib_ros.node.<module>` only when it runs."""
    def run(args) -> int:
        import importlib

        return getattr(importlib.import_module(f'randvib_ros.node.{module}'), function)(args)

    run.__name__ = function
    return run
