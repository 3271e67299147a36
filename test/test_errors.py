"""One error hierarchy: every error the package defines is a `RandvibError`, every warning a
`RandvibWarning`."""

import importlib
import inspect
import pkgutil

import randvib_ros
from randvib_ros.core.errors import RandvibError, RandvibWarning

SIGNALS = {'randvib_ros.node.client.Terminated'}
"""Not errors: SIGTERM raised as a KeyboardInterrupt, so that it stops a tool as Ctrl-C does."""


def defined_classes():
    """Every class defined in a module of the package, by its qualified name."""
    found = {}
    for info in pkgutil.walk_packages(randvib_ros.__path__, 'randvib_ros.'):
        if info.name.endswith('__main__'):
            continue                                    # running it is the command itself
        module = importlib.import_module(info.name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == info.name:
                found[f'{info.name}.{cls.__qualname__}'] = cls
    return found


def test_every_error_is_a_randvib_error():
    errors = {name: cls for name, cls in defined_classes().items()
              if issubclass(cls, BaseException) and not issubclass(cls, Warning)}
    assert {'randvib_ros.core.sweep.SweepCancelled', 'randvib_ros.recording.reader.LogError',
            'randvib_ros.recording.writer.RecordingError',
            'randvib_ros.node.client.ClientError'} <= set(errors)
    outside = sorted(name for name, cls in errors.items()
                     if not issubclass(cls, RandvibError) and name not in SIGNALS)
    assert outside == []


def test_every_warning_is_a_randvib_warning():
    warnings = {name: cls for name, cls in defined_classes().items() if issubclass(cls, Warning)}
    assert 'randvib_ros.core.extraction.CompletenessWarning' in warnings
    assert sorted(name for name, cls in warnings.items()
                  if not issubclass(cls, RandvibWarning)) == []
