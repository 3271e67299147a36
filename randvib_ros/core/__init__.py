"""
Analysis core: numpy, scipy and one numba kernel, no ROS, no files.

Every public function takes and returns plain numpy arrays and frozen dataclasses, in SI units
([m], [kg], [s], [Hz] for frequencies, [m/s^2] for accelerations, [(m/s^2)^2/Hz] for PSDs).
"""
