"""
`randvib bag info|record|replay|verify|export`: what `ros2 bag` would do, plus verify.

Registered in `randvib_ros.cli.COMMAND_MODULES`. Importing this module loads neither rclpy
nor mcap: each command imports what it needs when it runs (`info`, `verify` and `export`
never load rclpy).
"""

from __future__ import annotations

from randvib_ros.io.output_files import CSV_SUFFIXES, OutputPath
from randvib_ros.recording.layout import FLUSH_MODES, LOG_SUFFIX

DEFAULT_TARGET = '/randvib'


def register(subparsers) -> None:
    """Add the `bag` command group to the `randvib` parser."""
    bag = subparsers.add_parser('bag', help='MCAP logs of randvib nodes (what ros2 bag does, '
                                'plus verify)')
    sub = bag.add_subparsers(dest='bag_command', required=True, parser_class=type(bag))

    info = sub.add_parser('info', help='files, size, time span, topics with types and '
                          'counts, services, metadata (ros2 bag info)')
    info.add_argument('log', help='a .mcap file, a folder of them, or a split log name')
    info.add_argument('--json', action='store_true', help='print one JSON object')
    info.set_defaults(func=_run('bag', 'run_info'))

    record = sub.add_parser('record', help="record a node's topics to an MCAP log until "
                            'Ctrl-C (ros2 bag record -s mcap)')
    record.add_argument('-o', '--output', default='', action=OutputPath,
                        suffixes=(LOG_SUFFIX,), folder_ok=True,
                        help="a '.mcap' file or a folder, in an existing folder (default "
                             'randvib_<date-time>/)')
    record.add_argument('--target', default=DEFAULT_TARGET,
                        help=f'node whose topics to record (default {DEFAULT_TARGET})')
    record.add_argument('--topics', nargs='+', default=None,
                        help='topics (relative to --target or absolute; default: model_info, '
                             'sweep_results, evaluate_component/_service_event)')
    record.add_argument('--duration', type=float, default=None,
                        help='stop after this many seconds (default: at Ctrl-C)')
    record.add_argument('--max-bag-size', type=int, default=0,
                        help='split into numbered files before one exceeds this size [B]')
    record.add_argument('--max-bag-duration', type=float, default=0.0,
                        help='split into numbered files of at most this time span [s]')
    record.add_argument('--flush', choices=FLUSH_MODES, default='chunk',
                        help="when messages reach the OS: 'chunk' (1 MiB or 1 s at a time, "
                             "the default), 'message' (each as it arrives) or 'fsync' "
                             "(each, forced to the disk)")
    record.set_defaults(func=_run('bag_ros', 'run_record'))

    replay = sub.add_parser('replay', help="re-publish a log's topics with their original "
                            'timing (ros2 bag play)')
    replay.add_argument('log', help='a .mcap file, a folder of them, or a split log name')
    replay.add_argument('--rate', type=float, default=1.0,
                        help='speed factor: 2 plays twice as fast (default 1)')
    replay.add_argument('--topics', nargs='+', default=None,
                        help='replay only these topics (full names, as info lists them)')
    replay.add_argument('--delay', type=float, default=0.0,
                        help='seconds to wait after creating the publishers (default 0)')
    replay.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='SECONDS',
                        help='wait up to this long until every topic has a subscriber')
    replay.set_defaults(func=_run('bag_ros', 'run_replay'))

    verify = sub.add_parser('verify', help='recompute every logged request and sweep with '
                            'the current code and model; exit 1 past --tolerance')
    verify.add_argument('log', help='a .mcap file, a folder of them, or a split log name')
    verify.add_argument('--tolerance', type=float, default=1e-9,
                        help='largest relative difference accepted [-] (default 1e-9)')
    verify.add_argument('--no-sweeps', action='store_true',
                        help='recompute the evaluate requests only')
    verify.add_argument('--json', action='store_true', help='print one JSON object')
    verify.set_defaults(func=_run('bag', 'run_verify'))

    export = sub.add_parser('export', help="a log's sweep results as CSV or JSON")
    export.add_argument('log', help='a .mcap file, a folder of them, or a split log name')
    export.add_argument('--format', choices=('csv', 'json'), default=None,
                        help='default: json for an --output ending in .json, else csv')
    export.add_argument('-o', '--output', default='', action=OutputPath,
                        suffixes=(*CSV_SUFFIXES, '.json'),
                        help='.csv or .json file to write (default stdout)')
    export.set_defaults(func=_run('bag', 'run_export'))


def _run(module: str, function: str):
    """A command function that imports `randvib_ros.node.<module>` only when it runs."""
    def run(args) -> int:
        import importlib

        return getattr(importlib.import_module(f'randvib_ros.node.{module}'), function)(args)

    run.__name__ = function
    return run
