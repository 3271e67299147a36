"""Directions: component axes and base-excitation inputs."""

from __future__ import annotations

import numpy as np

from randvib_ros.core.errors import InputError, show
from randvib_ros.core.units import DIRECTIONS


def parse_axis(name: str, field: str = 'direction') -> int:
    """Axis index (0, 1, 2) of 'x', 'y' or 'z'."""
    key = str(name).strip().lower()
    if key not in DIRECTIONS:
        raise InputError(f"{field} must be one of 'x', 'y', 'z', got {show(name)}")
    return DIRECTIONS.index(key)


def parse_excitation(spec, default_axis: int, model_axes: tuple[int, ...],
                     field: str = 'excitation_direction') -> np.ndarray:
    """
    Unit vectors of the uncorrelated base inputs, shape (n_inputs, 3).

    Parameters
    ----------
    spec : str, sequence of 3 floats or None
        '' or None: along `default_axis` (the component's direction); 'x', 'y' or 'z';
        several axes such as 'xyz' for uncorrelated inputs of the same PSD along each
        (restricted to the axes the model has); 'ax,ay,az' or a 3-sequence: one input
        along that direction, normalised to unit length.
    default_axis : int
        Axis used when `spec` is empty.
    model_axes : tuple of int
        Axes the model has.
    field : str
        Name used in error messages.

    """
    eye = np.eye(3)
    if spec is None or (isinstance(spec, str) and spec.strip() == ''):
        return eye[[default_axis]]
    if isinstance(spec, str):
        text = spec.strip().lower()
        if text and all(ch in DIRECTIONS for ch in text) and len(set(text)) == len(text):
            axes = [DIRECTIONS.index(ch) for ch in text]
            if len(axes) > 1:
                axes = [a for a in axes if a in model_axes]
            missing = [DIRECTIONS[a] for a in axes if a not in model_axes]
            if missing or not axes:
                names = ''.join(DIRECTIONS[a] for a in model_axes)
                raise InputError(f'{field} must be an axis the model has ({names}), '
                                 f'got {show(spec)}')
            return eye[axes]
        try:
            vector = np.array([float(v) for v in text.split(',')])
        except ValueError:
            vector = np.array([])
        if vector.shape != (3,):
            raise InputError(f"{field} must be x, y, z, a combination like 'xyz' or a vector "
                             f"'ax,ay,az', got {show(spec)}")
    else:
        vector = np.asarray(spec, dtype=float)
        if vector.shape != (3,):
            raise InputError(f'{field} must have 3 components, got {show(spec)}')
    norm = np.linalg.norm(vector)
    if not np.isfinite(norm) or norm == 0:
        raise InputError(f'{field} must be a finite non-zero vector, got {show(spec)}')
    return (vector / norm)[None, :]
