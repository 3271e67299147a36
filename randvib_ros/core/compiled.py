"""The compiler settings shared by the core's compiled loops."""

import numba


def kernel(function):
    """
    Compile `function` as a core kernel: machine code cached on disk, the GIL released.

    Division follows IEEE rules (x / 0 gives inf or NaN, as in numpy) instead of raising:
    the check Python's rule needs blocks vectorisation, and every caller already refuses
    non-finite results.
    """
    return numba.njit(cache=True, nogil=True, error_model='numpy')(function)
