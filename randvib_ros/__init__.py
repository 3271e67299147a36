"""randvib_ros: random-vibration loads on flight equipment by the coupled modal method."""

__version__ = '0.1.0'
