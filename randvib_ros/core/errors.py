"""
The package's errors and warnings, and the command line's exit statuses.

Every message names the field, the rule and the value, on one line, so that the command line,
the ROS node and a log reader can show it as it is.
"""


MAX_SHOWN = 200
"""Longest rendering of a value in a message [characters]; longer ones are cut, with their
length."""


class RandvibError(Exception):
    """Base class of every error the package raises on purpose."""


class RandvibWarning(UserWarning):
    """Suspicious but valid input: the result is computed and the reason reported."""


class InputError(RandvibError, ValueError):
    """A request, option or PSD breaks a documented rule."""


class ModelError(RandvibError, ValueError):
    """A structural model is inconsistent or cannot be used."""


def show(value: object) -> str:
    """Render a value for a message: numpy scalars and arrays as plain Python, strings quoted."""
    if hasattr(value, 'tolist'):
        value = value.tolist()
    if isinstance(value, dict):
        return '{' + ', '.join(f'{k}={show(v)}' for k, v in value.items()) + '}'
    text = repr(value)
    if len(text) > MAX_SHOWN:                  # a request's megabyte string is not echoed back
        return f'{text[:MAX_SHOWN]}... ({len(text)} characters)'
    return text


def require(condition: bool, field: str, rule: str, value: object) -> None:
    """Raise `InputError` reading ``'<field> must <rule>, got <value>'`` unless `condition`."""
    if not condition:
        raise InputError(f'{field} must {rule}, got {show(value)}')


EXIT_FAILED = 1
"""Exit status of a command that failed (a ROS failure: no node, no answer, an aborted goal;
a log that cannot be written)."""

EXIT_BAD_INPUT = 2
"""Exit status for a `RandvibError` of the input (and argparse's own for a bad option)."""

EXIT_INTERRUPTED = 130
"""Exit status when stopped by Ctrl-C (128 + SIGINT)."""

EXIT_TERMINATED = 143
"""Exit status when stopped by SIGTERM (128 + 15)."""
