"""The `randvib ros` and `randvib bag` help pages: description, exit statuses, examples."""

import argparse
import re
import shlex

import pytest

from randvib_ros.commands.main import build_parser


def _subparsers(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return {}


def _tool_pages():
    """(command words, parser) of `ros`, `bag` and every tool under them, groups included."""
    pages = []

    def walk(words, parser):
        pages.append((words, parser))
        for name, child in _subparsers(parser).items():
            walk([*words, name], child)

    commands = _subparsers(build_parser())
    for group in ('ros', 'bag'):
        walk([group], commands[group])
    return pages


PAGES = _tool_pages()


def test_every_tool_has_a_page():
    names = {' '.join(words) for words, _ in PAGES}
    assert {'ros param list', 'ros param get', 'ros param set', 'ros param dump',
            'ros node list', 'ros node info', 'ros topic list', 'ros call', 'ros sweep',
            'ros echo', 'ros launch', 'ros interface show', 'bag info', 'bag record',
            'bag replay', 'bag verify', 'bag export'} <= names


@pytest.mark.parametrize('words, parser', PAGES, ids=[' '.join(w) for w, _ in PAGES])
def test_help_has_a_description_exit_statuses_and_a_working_example(words, parser):
    text = parser.format_help()
    assert parser.description and len(parser.description) > 40
    statuses = re.findall(r'^  (\d+|N) +\S', text.split('exit status:\n')[1], re.M)
    assert statuses[0] == '0' and '2' in statuses
    assert set(statuses) <= {'0', '1', '2', '130', '143', 'N'}
    examples = text.split('\nexample:\n' if '\nexample:\n' in text else '\nexamples:\n')[1]
    lines = [line.strip() for line in examples.splitlines() if line.strip()]
    assert lines
    for line in lines:
        argv = shlex.split(line.split(' > ')[0])
        assert argv[:1 + len(words)] == ['randvib', *words]
        build_parser().parse_args(argv[1:])          # the example is a valid command line


@pytest.mark.parametrize('words', [['ros', 'sweep'], ['bag', 'verify'], ['sweep'],
                                   ['envelope'], ['rank']])
def test_long_commands_take_quiet(words):
    assert build_parser().parse_args([*words, *_required(words), '--quiet']).quiet


def _required(words):
    return {'ros sweep': ['--node', '8', '--fc', '100', '--mu', '0.01'],
            'bag verify': ['run.mcap'], 'sweep': ['--node', '8', '--fc', '100', '--mu', '0.01'],
            'envelope': ['--node', '8'], 'rank': ['--mu', '0.01']}[' '.join(words)]
