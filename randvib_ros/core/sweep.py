"""Parametric sweeps over the component's hard-mounted frequency and mass ratio."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.errors import InputError, require
from randvib_ros.core.modal import ModalModel
from randvib_ros.core.psd import PsdSpec


class SweepCancelled(Exception):
    """Raised inside a sweep when its progress callback asks to stop."""


@dataclass(frozen=True)
class SweepGrid:
    """
    sigma over a grid of f_c x mu for one placement.

    Attributes
    ----------
    fc_hz : (n_fc,) float
        Hard-mounted frequencies [Hz].
    mu : (n_mu,) float
        Mass ratios [-].
    component_mass : (n_mu,) float
        Component masses [kg].
    sigma : (n_mu, n_fc) float
        RMS absolute acceleration of the component [m/s^2].
    miles_sigma : (n_mu, n_fc) float
        Miles' estimate on the bare mount PSD [m/s^2].
    modes_used : list of int
        1-based structure modes kept.

    """

    fc_hz: np.ndarray
    mu: np.ndarray
    component_mass: np.ndarray
    sigma: np.ndarray
    miles_sigma: np.ndarray
    modes_used: list[int]

    @property
    def envelope_sigma(self) -> np.ndarray:
        """Largest sigma over the f_c grid, per mu [m/s^2]."""
        return self.sigma.max(axis=1)

    @property
    def envelope_fc_hz(self) -> np.ndarray:
        """f_c of the largest sigma on the grid, per mu [Hz]."""
        return self.fc_hz[np.argmax(self.sigma, axis=1)]


def sweep_component(model: ModalModel, psd: PsdSpec, *, fc_hz: Sequence[float],
                    mu: Sequence[float] | None = None,
                    component_mass: Sequence[float] | None = None,
                    progress: Callable[[int, int], bool] | None = None,
                    **request) -> SweepGrid:
    """
    Evaluate every (f_c, mu) pair of a grid.

    Parameters
    ----------
    model, psd
        As for `evaluate_component`.
    fc_hz : sequence of float
        Hard-mounted frequencies [Hz].
    mu, component_mass : sequence of float
        Mass ratios [-] or masses [kg]: exactly one of the two.
    progress : callable(done, total) -> bool, optional
        Called after each point; returning False cancels (raises `SweepCancelled`).
    **request
        node_id, direction, excitation, damping, modes, method.

    """
    fc = np.atleast_1d(np.asarray(fc_hz, dtype=float))
    require(fc.ndim == 1 and len(fc) > 0, 'fc_hz', 'hold at least one frequency', fc_hz)
    if (mu is None) == (component_mass is None):
        raise InputError('mu or component_mass must be given, exactly one of the two, got '
                         f'{"both" if mu is not None else "neither"}')
    masses = None if component_mass is None else np.atleast_1d(np.asarray(component_mass, float))
    ratios = masses / model.total_mass if masses is not None else np.atleast_1d(
        np.asarray(mu, dtype=float))
    require(len(ratios) > 0, 'mu', 'hold at least one mass ratio', mu)
    sigma = np.empty((len(ratios), len(fc)))
    miles = np.empty_like(sigma)
    total = sigma.size
    modes_used: list[int] = []
    for i, ratio in enumerate(ratios):
        mass_arg = ({'component_mass': masses[i]} if masses is not None
                    else {'mass_ratio': ratio})
        for j, freq in enumerate(fc):
            load = evaluate_component(model, psd, hard_mounted_frequency_hz=freq,
                                      **mass_arg, **request)
            sigma[i, j], miles[i, j] = load.sigma, load.miles_sigma
            modes_used = load.modes_used
            done = i * len(fc) + j + 1
            if progress is not None and progress(done, total) is False:
                raise SweepCancelled(f'sweep cancelled after {done} of {total} points')
    return SweepGrid(fc_hz=fc, mu=ratios, component_mass=ratios * model.total_mass,
                     sigma=sigma, miles_sigma=miles, modes_used=modes_used)
