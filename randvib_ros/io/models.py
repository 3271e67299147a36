"""Model sources: 'builtin:<name>' for the built-in structures."""

from __future__ import annotations

import functools

from randvib_ros.core.errors import InputError
from randvib_ros.core.modal import ModalModel, solve_modes
from randvib_ros.core.truss import FeModel, assemble_truss, paper_truss

DEFAULT_MODEL = 'builtin:paper_truss'
_BUILTINS = {'paper_truss': paper_truss}
BUILTIN_PREFIX = 'builtin:'


@functools.lru_cache(maxsize=8)
def load_fe_model(source: str) -> FeModel:
    """The FE matrices of a model source (built-in structures only)."""
    name = _builtin_name(source)
    return assemble_truss(_BUILTINS[name]())


@functools.lru_cache(maxsize=8)
def load_model(source: str = DEFAULT_MODEL) -> ModalModel:
    """The fixed-base modal model of `source`, computed once per process."""
    return solve_modes(load_fe_model(source), source=source)


def _builtin_name(source: str) -> str:
    if not source.startswith(BUILTIN_PREFIX) or source[len(BUILTIN_PREFIX):] not in _BUILTINS:
        known = ', '.join(BUILTIN_PREFIX + n for n in _BUILTINS)
        raise InputError(f'model must be one of {known}, got {source!r}')
    return source[len(BUILTIN_PREFIX):]
