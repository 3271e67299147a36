"""Modal damping: one ratio for every mode, or a table against frequency."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from randvib_ros.core.errors import InputError, show

DEFAULT_DAMPING_RATIO = 0.05
"""The paper's (and ECSS's) default viscous damping ratio [-]: Q = 10."""


def quality_factor(zeta):
    """Q = 1 / (2 zeta) [-] of damping ratios `zeta` [-] (float or array)."""
    return 1.0 / (2.0 * zeta)


@dataclass(frozen=True)
class Damping:
    """
    Viscous damping ratio as a function of modal frequency.

    A single ratio applies to every mode. A table (like NASTRAN's TABDMP1) gives ratios at
    frequencies, interpolated linearly and held constant beyond its ends.

    Attributes
    ----------
    freq_hz : (n,) float
        Table frequencies [Hz], strictly increasing (one entry for a constant ratio).
    ratio : (n,) float
        Damping ratios zeta [-], each in (0, 1).

    """

    freq_hz: np.ndarray
    ratio: np.ndarray

    def __post_init__(self):
        freq = np.atleast_1d(np.asarray(self.freq_hz, dtype=float))
        ratio = np.atleast_1d(np.asarray(self.ratio, dtype=float))
        if freq.shape != ratio.shape or freq.ndim != 1 or len(freq) == 0:
            raise InputError('damping table must give one ratio per frequency, got '
                             f'{freq.size} frequencies and {ratio.size} ratios')
        bad = ~(np.isfinite(ratio) & (ratio > 0) & (ratio < 1))
        if bad.any():
            raise InputError(f'damping_ratio must be in (0, 1), got {show(ratio[bad][0])}')
        if len(freq) > 1 and not (np.all(np.isfinite(freq)) and np.all(np.diff(freq) > 0)):
            raise InputError(f'damping table frequencies must increase strictly [Hz], got '
                             f'{show(freq.tolist())}')
        object.__setattr__(self, 'freq_hz', freq)
        object.__setattr__(self, 'ratio', ratio)

    @classmethod
    def constant(cls, ratio: float) -> Damping:
        """The same ratio [-] on every mode."""
        return cls(np.array([0.0]), np.array([ratio], dtype=float))

    @property
    def is_constant(self) -> bool:
        """True when every mode gets the same ratio."""
        return len(self.ratio) == 1

    def at(self, freq_hz) -> np.ndarray:
        """Damping ratios [-] at modal frequencies `freq_hz` [Hz]."""
        freq = np.asarray(freq_hz, dtype=float)
        if self.is_constant:
            return np.full(freq.shape, self.ratio[0])
        return np.interp(freq, self.freq_hz, self.ratio)

    def quality_factor(self, freq_hz: float) -> float:
        """Q = 1 / (2 zeta) [-] at `freq_hz` [Hz]."""
        return float(quality_factor(self.at(freq_hz)))


def as_damping(value) -> Damping:
    """Accept a `Damping`, a ratio [-], or a table ((freq_hz...), (ratio...))."""
    if isinstance(value, Damping):
        return value
    if np.ndim(value) == 0:
        try:
            ratio = float(value)
        except (TypeError, ValueError):
            raise InputError('damping_ratio must be a number in (0, 1), '
                             f'got {show(value)}') from None
        return Damping.constant(ratio)
    freq, ratio = value
    return Damping(np.asarray(freq, float), np.asarray(ratio, float))
