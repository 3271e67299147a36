"""The component of a request: its mass or mass ratio and hard-mounted frequency, validated."""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from randvib_ros.core.errors import InputError, require, show
from randvib_ros.core.modal import ModalModel
from randvib_ros.core.placement import Placement
from randvib_ros.core.psd import PsdSpec

MAX_MASS_RATIO = 1.0
"""Largest component-to-structure mass ratio accepted [-]."""

MIN_MASS_RATIO = 1e-12
"""Smallest component-to-structure mass ratio accepted [-]. A lighter component does not load
the structure (its results equal those at 1e-12 to about 1e-7), and below about 1e-30 double
precision no longer resolves it: sigma grows without bound instead of levelling off."""

FC_RANGE_FACTOR = 1000.0
"""Decades allowed between f_c and the structure's modes [-]: f_c must lie from the lowest
fixed-base frequency / `FC_RANGE_FACTOR` to the highest x `FC_RANGE_FACTOR`. Farther out the
component is rigid or isolated (sigma has levelled off to its limit), and the coupled
eigenproblem, whose stiffness mixes (f_c / f_structure)^2, loses double precision."""


@dataclass(frozen=True)
class ComponentSpec:
    """
    One component as asked: its hard-mounted frequency and its mass or mass ratio.

    Attributes
    ----------
    fc_hz : float
        Hard-mounted natural frequency f_c [Hz].
    mu : float, optional
        Mass ratio m_c / total structure mass [-].
    component_mass : float, optional
        m_c [kg]. Exactly one of `mu` and `component_mass` is given (None or 0 is absent).

    """

    fc_hz: float
    mu: float | None = None
    component_mass: float | None = None


@dataclass(frozen=True)
class ComponentCase:
    """
    A validated component request: a placement and one component.

    Attributes
    ----------
    placement : Placement
        Node, direction, inputs, modes, damping and method.
    component_mass : float
        m_c [kg].
    mu : float
        m_c / total structure mass [-].
    fc_hz : float
        Hard-mounted natural frequency f_c [Hz].

    """

    placement: Placement
    component_mass: float
    mu: float
    fc_hz: float

    node_id = property(lambda self: self.placement.node_id, doc='Structure node.')
    axis = property(lambda self: self.placement.axis, doc='Component axis (0, 1, 2).')
    dof = property(lambda self: self.placement.dof, doc='Row of the mode shapes.')
    excitation = property(lambda self: self.placement.excitation, doc='Input unit vectors.')
    damping = property(lambda self: self.placement.damping, doc='Modal damping.')
    selection = property(lambda self: self.placement.selection, doc='Kept modes.')
    method = property(lambda self: self.placement.method, doc='Method name.')


def validate_components(model: ModalModel, psd: PsdSpec, *, fc_hz, component_mass=None,
                        mu=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """
    Check component masses or mass ratios and hard-mounted frequencies.

    Parameters
    ----------
    model : ModalModel
        Gives the total mass [kg] that mass ratios refer to.
    psd : PsdSpec
        Its band [Hz] decides the out-of-band warning.
    fc_hz : float or array
        f_c [Hz], finite, positive and within `FC_RANGE_FACTOR` of the model's frequencies.
    component_mass, mu : float or array, optional
        m_c [kg] or mu [-]: exactly one of the two given and greater than zero (None or 0
        means absent, as ROS fields arrive as zero); mu from `MIN_MASS_RATIO` to
        `MAX_MASS_RATIO`.

    Returns
    -------
    (component_mass, mu, fc_hz, warnings)
        Float arrays [kg], [-], [Hz] and the warning texts.

    """
    mass_given = not _absent(component_mass)
    ratio_given = not _absent(mu)
    require(mass_given != ratio_given, 'component_mass or mu',
            'be given, exactly one of the two greater than zero',
            {'component_mass': component_mass, 'mu': mu})
    total = model.total_mass
    if mass_given:
        mass = _finite_positive(component_mass, 'component_mass', '[kg]')
        ratio = mass / total
        if _any(ratio > MAX_MASS_RATIO):
            require(False, 'component_mass',
                    f'be at most {MAX_MASS_RATIO:g} x the structure mass ({total:.4g} kg)',
                    _first(mass, ratio > MAX_MASS_RATIO))
    else:
        ratio = _finite_positive(mu, 'mu', '[-]', MAX_MASS_RATIO)
        mass = ratio * total
    if _any(ratio < MIN_MASS_RATIO):
        field, value = (('component_mass', mass) if mass_given else ('mu', ratio))
        require(False, field, f'be at least {MIN_MASS_RATIO:g} x the structure mass '
                f'({MIN_MASS_RATIO * total:.4g} kg): a lighter component does not load it',
                _first(value, ratio < MIN_MASS_RATIO))
    fc = _finite_positive(fc_hz, 'fc_hz', '[Hz]')
    f_min, f_max = model.frequency_range_hz
    fc_low, fc_high = f_min / FC_RANGE_FACTOR, f_max * FC_RANGE_FACTOR
    outside_model = (fc < fc_low) | (fc > fc_high)
    if _any(outside_model):
        require(False, 'fc_hz',
                f'lie within {FC_RANGE_FACTOR:g} x of the structure modes ({fc_low:.4g} to '
                f'{fc_high:.4g} Hz): the component is rigid or isolated beyond, and double '
                'precision fails', _first(fc, outside_model))
    notes = []
    f_lo, f_hi = psd.band_hz
    outside = (fc < f_lo) | (fc > f_hi)
    if _any(outside):
        notes.append(f'fc_hz {_first(fc, outside):g} Hz lies outside the PSD '
                     f"band {f_lo:g}-{f_hi:g} Hz: Miles' estimate is zero there")
    return mass, ratio, fc, notes


def component_case(model: ModalModel, psd: PsdSpec, placement: Placement,
                   component: ComponentSpec) -> tuple[ComponentCase, list[str]]:
    """One component [kg or -, Hz] at a resolved placement: the case and its warnings."""
    mass, ratio, fc, notes = validate_components(
        model, psd, fc_hz=component.fc_hz, component_mass=component.component_mass,
        mu=component.mu)
    require(mass.ndim == 0 and fc.ndim == 0, 'fc_hz and component_mass or mu',
            'be single numbers for one component', (fc.shape, mass.shape))
    return ComponentCase(placement, float(mass), float(ratio), float(fc)), notes


def _absent(value) -> bool:
    """None or a scalar zero: a field left at its ROS default."""
    if type(value) is float:
        return value == 0.0
    return value is None or (np.ndim(value) == 0 and value == 0)


def _finite_positive(value, field: str, unit: str, upper: float | None = None) -> np.ndarray:
    """`value` as a float array, every element finite, positive (and at most `upper`)."""
    if type(value) is float and math.isfinite(value) and value > 0 and (
            upper is None or value <= upper):
        return np.asarray(value)                      # the usual single number: fast path
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f'{field} must be a number {unit}, got {show(value)}') from None
    ok = np.isfinite(array) & (array > 0)
    if upper is not None:
        ok &= array <= upper
    rule = (f'be in (0, {upper:g}] {unit}' if upper is not None
            else f'be finite and positive {unit}')
    if array.size == 0 or not np.all(ok):
        require(False, field, rule, _first(array, ~ok) if array.size else value)
    return array


def _any(mask) -> bool:
    """Whether a boolean array holds anywhere (a numpy scalar without the reduction)."""
    return bool(mask) if mask.ndim == 0 else bool(mask.any())


def _first(values: np.ndarray, mask: np.ndarray):
    """The first element of `values` where `mask` holds (values itself for a scalar)."""
    values = np.asarray(values)
    return values.item() if values.ndim == 0 else values[np.asarray(mask)][0]


def check_grid(freq_hz) -> np.ndarray:
    """A user output grid [Hz]: at least two frequencies, finite, positive, increasing."""
    grid = np.asarray(freq_hz, dtype=float)
    require(grid.ndim == 1 and len(grid) >= 2, 'freq_hz', 'hold at least two frequencies',
            grid.shape)
    require(bool(np.all(np.isfinite(grid)) and np.all(grid > 0)), 'freq_hz',
            'be finite and positive [Hz]', grid[~(np.isfinite(grid) & (grid > 0))][:1].tolist())
    require(bool(np.all(np.diff(grid) > 0)), 'freq_hz', 'increase strictly [Hz]', 'a decrease')
    return grid
