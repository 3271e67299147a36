"""Core results as JSON-ready dictionaries, accelerations in [g] (the user's unit)."""

from __future__ import annotations

import numpy as np

from randvib_ros.core.analysis import ComponentLoad
from randvib_ros.core.modal import ModalModel
from randvib_ros.core.sweep import SweepGrid
from randvib_ros.core.units import DIRECTIONS, accel_psd_to_g2, accel_to_g


def _floats(values) -> list[float]:
    return [float(v) for v in np.ravel(values)]


def load_to_dict(load: ComponentLoad, with_arrays: bool = True) -> dict:
    """The `randvib evaluate --json` object."""
    case = load.case
    out = {
        'node_id': case.node_id,
        'direction': DIRECTIONS[case.axis],
        'excitation': [_floats(v) for v in case.excitation],
        'component_mass_kg': case.component_mass,
        'mass_ratio': case.mass_ratio,
        'hard_mounted_frequency_hz': case.hard_mounted_frequency_hz,
        'method': case.method,
        'sigma_g': accel_to_g(load.sigma),
        'peak_3sigma_g': accel_to_g(load.peak_3sigma),
        'expected_peak_g': accel_to_g(load.expected_peak),
        'peak_duration_s': load.duration_s,
        'zero_crossing_rate_hz': load.zero_crossing_rate_hz,
        'miles_sigma_g': accel_to_g(load.miles_sigma),
        'miles_ratio': load.miles_ratio,
        'interface_sigma_g': accel_to_g(load.interface_sigma),
        'bare_sigma_g': accel_to_g(load.bare_sigma),
        'modes_used': load.modes_used,
        'excluded_effective_mass_kg': _floats(case.selection.excluded_effective_mass),
        'coupled_frequencies_hz': _floats(load.coupled_frequencies_hz),
        'warnings': list(load.warnings),
    }
    if with_arrays:
        out.update({
            'frequency_hz': _floats(load.freq_hz),
            'input_psd_g2_per_hz': _floats(accel_psd_to_g2(load.input_psd)),
            'bare_psd_g2_per_hz': _floats(accel_psd_to_g2(load.bare_psd)),
            'interface_psd_g2_per_hz': _floats(accel_psd_to_g2(load.interface_psd)),
            'component_psd_g2_per_hz': _floats(accel_psd_to_g2(load.component_psd)),
        })
    return out


def sweep_to_dict(grid: SweepGrid) -> dict:
    """The `randvib sweep --json` object: sigma_g is a list per mu, over fc_hz."""
    return {
        'fc_hz': _floats(grid.fc_hz),
        'mu': _floats(grid.mu),
        'component_mass_kg': _floats(grid.component_mass),
        'sigma_g': [_floats(row) for row in accel_to_g(grid.sigma)],
        'miles_sigma_g': [_floats(row) for row in accel_to_g(grid.miles_sigma)],
        'envelope_sigma_g': _floats(accel_to_g(grid.envelope_sigma)),
        'envelope_fc_hz': _floats(grid.envelope_fc_hz),
        'modes_used': grid.modes_used,
    }


def modes_to_dict(model: ModalModel) -> dict:
    """The `randvib modes --json` object: the model's Table 1."""
    percent = 100 * model.effective_mass / model.total_mass
    return {
        'model': model.source,
        'name': model.name,
        'total_mass_kg': model.total_mass,
        'modal_mass_kg': {DIRECTIONS[a]: float(model.effective_mass[:, a].sum())
                          for a in model.axes},
        'modes': [
            {
                'mode': k + 1,
                'frequency_hz': float(model.frequencies_hz[k]),
                'effective_mass_kg': {DIRECTIONS[a]: float(model.effective_mass[k, a])
                                      for a in model.axes},
                'effective_mass_percent': {DIRECTIONS[a]: float(percent[k, a])
                                           for a in model.axes},
                'participation_kg05': {DIRECTIONS[a]: float(model.participation[k, a])
                                       for a in model.axes},
            }
            for k in range(model.mode_count)
        ],
    }
