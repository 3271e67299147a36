"""
What the command modules share.

The parser class, the help page of a tool, comma lists, and the runners imported only when
they run.
"""

from __future__ import annotations

import argparse
import importlib
import textwrap

import numpy as np

from randvib_ros.core.errors import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_TERMINATED,
    InputError,
)

EXIT_STATUSES = {
    0: 'done',
    EXIT_FAILED: 'ROS failed: the node is not on the graph (not started, another '
                 'ROS_DOMAIN_ID) or did not answer in time',
    EXIT_BAD_INPUT: 'bad input, or a request the node refused: one line on stderr, nothing '
                    'on stdout',
    EXIT_INTERRUPTED: 'stopped by Ctrl-C',
    EXIT_TERMINATED: 'stopped by SIGTERM',
}
"""What the tools' exit statuses mean, unless a tool says otherwise (`tool_parser`)."""


class Parser(argparse.ArgumentParser):
    """Argument errors as one line on stderr, exit status 2."""

    def error(self, message):
        """Print `message` as one line and exit with status 2."""
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {message}\n')


def tool_parser(subparsers, name: str, summary: str, description: str, examples: list[str],
                statuses: dict | None = None) -> argparse.ArgumentParser:
    """
    A tool's parser: its --help has the description, the exit statuses and the examples.

    `statuses` changes or adds entries of `EXIT_STATUSES` for this tool; None drops one.
    """
    statuses = {**EXIT_STATUSES, **(statuses or {})}
    lines = ['exit status:'] + [
        textwrap.fill(text, 79, initial_indent=f'  {code:<4} ', subsequent_indent=' ' * 7)
        for code, text in statuses.items() if text is not None]
    lines += ['', 'example:' if len(examples) == 1 else 'examples:']
    lines += [f'  {example}' for example in examples]
    text = '\n\n'.join(textwrap.fill(paragraph, 79) for paragraph in description.split('\n\n'))
    return subparsers.add_parser(name, help=summary, description=text, epilog='\n'.join(lines),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)


def run_later(module: str, function: str):
    """
    A command function that imports `randvib_ros.<module>` only when it runs.

    So that building the parser (every `--help`, every analysis command) loads neither rclpy
    nor mcap: `module` is relative to the package ('commands.ros_tools', 'node.bag_ros').
    """
    def run(args) -> int:
        return getattr(importlib.import_module(f'randvib_ros.{module}'), function)(args)

    run.__name__ = function
    return run


def parse_float_list(text: str, field: str, log_range: bool = True) -> np.ndarray:
    """A comma list 'a,b,c' or, with `log_range`, 'START:STOP:N' log-spaced."""
    try:
        if log_range and text.count(':') == 2:
            start, stop, count = text.split(':')
            if int(count) < 1:
                raise ValueError
            return np.geomspace(float(start), float(stop), int(count))
        return np.array([float(v) for v in text.split(',')])
    except ValueError:
        shape = "'a,b,c' or 'START:STOP:N'" if log_range else "'a,b,c'"
        raise InputError(f'{field} must be numbers {shape}, got {text!r}') from None
