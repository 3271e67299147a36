"""Core results as JSON-ready dictionaries, accelerations in [g] (the user's unit)."""

from __future__ import annotations

import numpy as np

from randvib_ros.core.analysis import ComponentLoad
from randvib_ros.core.design import MassAccelerationCurve, MountingRank, Tuning
from randvib_ros.core.modal import ModalModel
from randvib_ros.core.psd import PsdSpec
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
        'interface_force_rms_n': load.interface_force_rms,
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
            'interface_force_psd_n2_per_hz': _floats(load.interface_force_psd),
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
        'method': grid.method,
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


def curve_to_dict(curve: MassAccelerationCurve) -> dict:
    """The `randvib envelope --json` object: the mass-acceleration curve in g."""
    asymptote = curve.asymptote
    return {
        'mu': _floats(curve.mu),
        'component_mass_kg': _floats(curve.component_mass),
        'envelope_sigma_g': _floats(accel_to_g(curve.sigma)),
        'envelope_fc_hz': _floats(curve.fc_hz),
        'miles_sigma_g': float(accel_to_g(curve.miles_sigma)),
        'limit_sigma_g': float(accel_to_g(curve.limit_sigma)),
        'limit_fc_hz': curve.limit_fc_hz,
        'asymptote': None if asymptote is None else {
            'mode': asymptote.mode_number,
            'mount_shape_kg_05': asymptote.mount_shape,
            'effective_mass_kg': asymptote.effective_mass,
            'mount_sigma_g': float(accel_to_g(asymptote.mount_rms)),
            'tuned_amplification': asymptote.tuned_amplification,
            'sigma_g': float(accel_to_g(asymptote.component_rms)),
        },
    }


def mass_acceleration_csv(curve: MassAccelerationCurve) -> str:
    """The mass-acceleration curve as CSV text: one row per mass, accelerations in g."""
    lines = ['component_mass_kg,mass_ratio,envelope_sigma_g,envelope_fc_hz,miles_sigma_g']
    miles = float(accel_to_g(curve.miles_sigma))
    for mass, mu, sigma, fc in zip(curve.component_mass, curve.mu, accel_to_g(curve.sigma),
                                   curve.fc_hz):
        lines.append(f'{mass:.6g},{mu:.6g},{sigma:.6g},{fc:.6g},{miles:.6g}')
    return '\n'.join(lines) + '\n'


def rank_to_dict(rows: list[MountingRank]) -> dict:
    """The `randvib rank --json` object, worst position first."""
    return {'positions': [{'node_id': r.node_id, 'direction': r.direction,
                           'excitation': r.excitation, 'envelope_sigma_g': float(
                               accel_to_g(r.sigma)), 'envelope_fc_hz': r.fc_hz}
                          for r in rows]}


def tuning_to_dict(tuning: Tuning) -> dict:
    """The `randvib tune --json` object."""
    return {
        'component_mass_kg': tuning.component_mass,
        'best_fc_hz': tuning.best_fc_hz,
        'best_sigma_g': float(accel_to_g(tuning.best_sigma)),
        'best_stiffness_n_per_m': tuning.best_stiffness,
        'allowable_sigma_g': float(accel_to_g(tuning.allowable)),
        'avoid_fc_hz': [list(pair) for pair in tuning.avoid_hz],
        'fc_hz': _floats(tuning.fc_hz),
        'sigma_g': _floats(accel_to_g(tuning.sigma)),
    }


def spec_to_dict(spec: PsdSpec) -> dict:
    """A breakpoint PSD: frequencies [Hz], levels [g^2/Hz], slopes [dB/oct] and grms."""
    return {
        'frequency_hz': _floats(spec.freq_hz),
        'level_g2_per_hz': _floats(accel_psd_to_g2(spec.level)),
        'slope_db_per_octave': _floats(spec.slopes_db_per_octave),
        'grms': float(accel_to_g(spec.rms())),
    }
