"""
Paths the command line writes to: one rule for every option naming an output file.

A command checks its output paths as it parses them, before any work, so that a run of minutes
never ends in a traceback because a folder is missing. The rule: the path ends in a suffix
its writer supports, its folder exists (never created here) and it is not itself a folder
(unless the writer makes one, as `randvib bag record -o NAME` does).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import os

from randvib_ros.core.errors import InputError, show

PLOT_SUFFIXES = ('.png', '.pdf', '.svg')
"""Figure files by suffix (matplotlib picks the format from it)."""

CSV_SUFFIXES = ('.csv',)

EXIT_BAD_INPUT = 2
"""Exit status of the command line for bad input (argparse's own for a bad option)."""


def _alternatives(items: Sequence[str]) -> str:
    """'a', 'a or b', 'a, b or c'."""
    return items[0] if len(items) == 1 else f'{", ".join(items[:-1])} or {items[-1]}'


def check_output_path(path: str, field: str, suffixes: Sequence[str],
                      folder_ok: bool = False) -> str:
    """
    `path` if a writer may create (or replace) the file it names; `InputError` otherwise.

    Parameters
    ----------
    path : str
        The path as the user gave it.
    field : str
        The option's name in the message ('plot', 'csv', 'output').
    suffixes : sequence of str
        Suffixes the writer supports ('.png', ...), matched exactly.
    folder_ok : bool
        A path without one of `suffixes` names a folder the writer creates or fills.

    Raises
    ------
    InputError
        One line naming the field, the rule and the value, and what is wrong with it.

    """
    rule = f'in an existing folder ending in {_alternatives(suffixes)}'
    rule = f'{rule} or naming a folder' if folder_ok else rule
    target = path.rstrip(os.sep) or path                # 'run/' names the folder 'run'
    folder = os.path.dirname(target) or os.curdir
    suffix_ok = os.path.splitext(target)[1] in suffixes
    as_folder = folder_ok and not suffix_ok
    if not path:
        problem = 'an empty path'
    elif not os.path.isdir(folder):
        problem = f'no folder {show(folder)}'
    elif not (suffix_ok or as_folder):
        problem = None                                  # the rule says it all
    elif os.path.exists(target) and os.path.isdir(target) != as_folder:
        problem = 'an existing file' if as_folder else 'a folder'
    else:
        return path
    detail = f' ({problem})' if problem else ''
    raise InputError(f'{field} must be a path {rule}, got {show(path)}{detail}')


class OutputPath(argparse.Action):
    """
    An option naming a file the command writes, checked by `check_output_path` as parsed.

    A path that fails the rule ends the command with one line on stderr and exit status 2
    (`parser.exit`), as argparse does for any other bad option.
    """

    def __init__(self, option_strings, dest, suffixes: Sequence[str] = CSV_SUFFIXES,
                 folder_ok: bool = False, **kwargs):
        super().__init__(option_strings, dest, **kwargs)
        self.suffixes = tuple(suffixes)
        self.folder_ok = folder_ok

    def __call__(self, parser, namespace, values, option_string=None):
        """Keep the path, or end the command with the rule it breaks."""
        try:
            check_output_path(values, self.dest, self.suffixes, self.folder_ok)
        except InputError as exc:
            parser.exit(EXIT_BAD_INPUT, f'{parser.prog.split()[0]}: error: {exc}\n')
        setattr(namespace, self.dest, values)
