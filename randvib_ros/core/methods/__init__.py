"""
The registry of methods: every name a request, an option or a parameter may give.

Each method is one module of this package implementing `protocol.Method`; adding one means
writing its module and listing it in `REGISTRY`. Every list of methods a user reads (command
help, the node's parameter description, the interface comments, config/randvib.yaml) comes
from here (`method_list`).
"""

from __future__ import annotations

from randvib_ros.core.errors import require
from randvib_ros.core.methods import modal, paper, receptance
from randvib_ros.core.methods.protocol import Method

REGISTRY: dict[str, Method] = {method.name: method
                               for method in (modal.METHOD, paper.METHOD, receptance.METHOD)}
"""The methods by name, the default first."""

METHODS = tuple(REGISTRY)
"""Their names."""

DEFAULT_METHOD = METHODS[0]
"""The method of a request that names none."""


def method_named(name: str) -> Method:
    """The method called `name`; an `InputError` naming the choices for any other value."""
    require(name in METHODS, 'method', f'be one of {", ".join(METHODS)}', name)
    return REGISTRY[name]


def method_list(summaries: bool = False) -> str:
    """
    The methods as text, "'modal', 'paper' or 'receptance'", each with its summary if asked.

    Every list of methods a user reads is this text, so none forgets a method.
    """
    names = [f"'{name}'" + (f' ({method.summary})' if summaries else '')
             for name, method in REGISTRY.items()]
    return f'{", ".join(names[:-1])} or {names[-1]}' if len(names) > 1 else names[0]
