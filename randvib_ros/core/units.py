"""Unit conversions at the user's boundary (SI inside the package)."""

STANDARD_GRAVITY = 9.80665
"""Standard acceleration of gravity g_n [m/s^2]."""

DIRECTIONS = ('x', 'y', 'z')
"""Names of the three translation axes, in index order."""


def accel_to_g(accel):
    """Convert an acceleration [m/s^2] to [g]."""
    return accel / STANDARD_GRAVITY


def accel_psd_to_g2(psd):
    """Convert an acceleration PSD [(m/s^2)^2/Hz] to [g^2/Hz]."""
    return psd / STANDARD_GRAVITY**2


def g2_to_accel_psd(psd_g2):
    """Convert an acceleration PSD [g^2/Hz] to [(m/s^2)^2/Hz]."""
    return psd_g2 * STANDARD_GRAVITY**2
