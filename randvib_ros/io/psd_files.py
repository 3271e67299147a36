"""PSD specifications from names, inline breakpoints and CSV files."""

from __future__ import annotations

import os
import re

from randvib_ros.core.errors import InputError, show
from randvib_ros.core.psd import PRESET_NAMES, PsdSpec, make_psd, parse_breakpoints, preset_psd
from randvib_ros.io import input_files

DEFAULT_PSD = 'paper'


def is_breakpoint_text(text: str) -> bool:
    """
    Whether a `psd` value is inline breakpoints 'F:S,F:S' rather than a file path.

    Decided by the text alone (a ':' and neither a path separator nor a '.csv' ending), never
    by looking at the file system, so that the answer says nothing about which files exist.
    """
    text = text.strip()
    return ':' in text and os.sep not in text and not text.lower().endswith('.csv')


def psd_file_path(spec: str) -> str | None:
    """The file path a `psd` value names, or None for a preset or inline breakpoints."""
    text = spec.strip()
    if text in PRESET_NAMES or is_breakpoint_text(text):
        return None
    return text


def resolve_psd(spec: str, unit: str = 'g2') -> PsdSpec:
    """
    A preset name, a CSV file path, or inline breakpoints 'F:S,F:S,...'.

    Levels of files and breakpoints are in `unit`: 'g2' [g^2/Hz] or 'si' [(m/s^2)^2/Hz].
    """
    text = spec.strip()
    if text in PRESET_NAMES:
        return preset_psd(text)
    if is_breakpoint_text(text):
        return parse_breakpoints(text, unit)
    if os.path.exists(text):
        return read_psd_csv(text, unit)
    if _names_a_file(text):
        raise InputError(f'psd file must exist, got no file {show(spec)}')
    raise InputError(f'psd must be a preset ({", ".join(PRESET_NAMES)}), a CSV file or '
                     f"breakpoints 'F:S,F:S', got {show(spec)}")


def read_psd_csv(path: str, unit: str = 'g2') -> PsdSpec:
    """
    Read a two-column table of frequency [Hz] and level; a non-numeric header row is skipped.

    Columns are separated by commas, semicolons, tabs or spaces; comment lines start with '#'.
    The file is opened as `input_files.PSD_FILE` (a regular file of at most 1 MiB).
    """
    freq, level = [], []
    text = input_files.read_text(path, input_files.PSD_FILE)
    rows = [_SEPARATORS.split(line.strip()) for line in text.splitlines()
            if line.strip() and not line.lstrip().startswith('#')]
    for number, row in enumerate(rows, start=1):
        try:
            f, s = float(row[0]), float(row[1])
        except (ValueError, IndexError):
            if number == 1 and not _is_number(row[0]):
                continue  # header
            # The row itself is not echoed: `psd` can be set remotely, and the reason goes back
            # to the caller, so echoing would disclose a line of any file the node can read.
            raise InputError('psd file rows must hold two numbers (Hz, level), got a '
                             f'non-numeric row {number} (comments and blank lines not counted) '
                             f'in {path}') from None
        freq.append(f)
        level.append(s)
    return make_psd(freq, level, unit, name=os.path.basename(path))


_SEPARATORS = re.compile(r'[\s,;]+')
"""Column separators of a PSD table: commas, semicolons, tabs or spaces, in any number."""


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _names_a_file(text: str) -> bool:
    """Whether a `psd` value that is no preset nor breakpoints reads as a file path."""
    return os.sep in text or '/' in text or bool(os.path.splitext(text)[1])
