"""The warning class of suspicious but valid input."""


class RandvibWarning(UserWarning):
    """Suspicious but valid input: the result is computed and the reason reported."""
