"""
The paper's published numbers and the comparison of this package against them.

Source: "Evaluation of Flight Equipment Acceleration Caused by Random Vibration Loads"
(Ferrari et al.), Sec. III: Table 1 (modes of the truss), Table 2 (cases),
Tables 3 and 4 (sigma_delta [g] by NASTRAN and by the paper's own program), and Sec. III.B
(case A's light-component asymptote). Errata as in docs/reference-truss.md: cases B and E
use modes 1-5, and case B at 191.6 Hz, mu = 0.01 is a misprint (11.60 / 11.62 g).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

TABLE_1 = (
    # mode, frequency [Hz], effective mass x [%], effective mass y [%]
    (1, 22.5, 0.08, 64.61),
    (2, 91.9, 2.73, 20.16),
    (3, 144.4, 77.39, 0.63),
    (4, 191.6, 0.02, 4.95),
    (5, 277.3, 0.12, 1.94),
    (6, 346.6, 0.51, 0.52),
    (7, 391.7, 2.15, 0.43),
    (8, 406.2, 3.61, 0.01),
    (9, 458.1, 2.46, 0.04),
)

CASE_A_MODE_3 = {'mount_shape_abs': 0.1715, 'effective_mass_kg': 55.34, 'sigma_yc_g': 8.59}


@dataclass(frozen=True)
class PaperCase:
    """One of Table 2's placements: node, excitation, component direction and mode set."""

    name: str
    node_id: int
    excitation: str
    direction: str
    modes: str


CASES = {
    'A': PaperCase('A', 8, 'x', 'x', '2,3,7,8,9'),
    'B': PaperCase('B', 8, 'y', 'y', '1-5'),
    'C': PaperCase('C', 8, 'y', 'x', '1-5,7-9'),
    'D': PaperCase('D', 11, 'x', 'x', '2,3,7,8,9'),
    'E': PaperCase('E', 11, 'y', 'y', '1-5'),
    'F': PaperCase('F', 11, 'y', 'x', '1-5,7-9'),
}

TABLES_3_4 = (
    # case, f_c [Hz], mu [-], NASTRAN [g], present method [g]
    ('A', 91.9, 0.001, 11.40, 11.46), ('A', 91.9, 0.01, 10.87, 10.98),
    ('A', 144.4, 0.001, 55.43, 55.73), ('A', 144.4, 0.01, 34.66, 34.96),
    ('A', 391.7, 0.001, 21.10, 20.92), ('A', 391.7, 0.01, 16.99, 17.33),
    ('A', 406.2, 0.001, 21.64, 21.61), ('A', 406.2, 0.01, 17.15, 17.47),
    ('A', 458.1, 0.001, 22.72, 23.22), ('A', 458.1, 0.01, 15.96, 15.98),
    ('B', 22.5, 0.001, 23.94, 23.93), ('B', 22.5, 0.01, 13.39, 13.40),
    ('B', 91.9, 0.001, 22.09, 22.19), ('B', 91.9, 0.01, 14.24, 14.29),
    ('B', 144.4, 0.001, 9.08, 9.07), ('B', 144.4, 0.01, 8.52, 8.51),
    ('B', 191.6, 0.001, 14.65, 14.69), ('B', 191.6, 0.01, 11.60, 11.62),
    ('B', 277.3, 0.001, 9.69, 9.78), ('B', 277.3, 0.01, 8.11, 8.04),
    ('D', 91.9, 0.001, 8.64, 8.68), ('D', 91.9, 0.01, 8.56, 8.61),
    ('D', 144.4, 0.001, 34.09, 34.24), ('D', 144.4, 0.01, 27.26, 27.39),
    ('D', 391.7, 0.001, 23.98, 24.12), ('D', 391.7, 0.01, 15.58, 16.14),
    ('D', 406.2, 0.001, 25.30, 25.09), ('D', 406.2, 0.01, 16.06, 16.40),
    ('D', 458.1, 0.001, 19.27, 18.61), ('D', 458.1, 0.01, 14.54, 14.12),
    ('E', 22.5, 0.001, 10.58, 10.55), ('E', 22.5, 0.01, 8.94, 8.93),
    ('E', 91.9, 0.001, 20.23, 20.32), ('E', 91.9, 0.01, 13.51, 13.57),
    ('E', 144.4, 0.001, 6.74, 6.78), ('E', 144.4, 0.01, 6.44, 6.48),
    ('E', 191.6, 0.001, 6.00, 6.09), ('E', 191.6, 0.01, 5.80, 5.89),
    ('E', 277.3, 0.001, 12.40, 12.51), ('E', 277.3, 0.01, 8.34, 8.40),
)

MISPRINTED_ROWS = {('B', 191.6, 0.01)}

FREQUENCY_TOLERANCE = 1e-3       # Table 1 frequencies, relative [-]
PERCENT_TOLERANCE = 0.05         # Table 1 effective masses [percentage points]
PRESENT_TOLERANCE = 0.015        # 'paper' method with the paper's modes vs its own column [-]
NASTRAN_TOLERANCE = 0.010        # 'modal' method with all modes vs NASTRAN [-]
DIRECT_TOLERANCE = 1e-6          # 'modal' vs the direct FRF of the complete model [-]


def table_1_rows(model) -> list[dict]:
    """Table 1 against the model: frequency and effective-mass percentages per mode."""
    percent = 100 * model.effective_mass / model.total_mass
    rows = []
    for mode, freq, pct_x, pct_y in TABLE_1:
        k = mode - 1
        got = (float(model.frequencies_hz[k]), float(percent[k, 0]), float(percent[k, 1]))
        ok = bool(abs(got[0] / freq - 1) <= FREQUENCY_TOLERANCE
                  and abs(got[1] - pct_x) <= PERCENT_TOLERANCE
                  and abs(got[2] - pct_y) <= PERCENT_TOLERANCE)
        rows.append({'mode': mode, 'paper': (freq, pct_x, pct_y), 'computed': got, 'ok': ok})
    return rows


def table_3_4_rows(model, psd) -> list[dict]:
    """Tables 3 and 4: 'paper' method (paper's modes) and 'modal' method (all modes)."""
    from randvib_ros.core.analysis import evaluate_component
    from randvib_ros.core.placement import PlacementSpec
    from randvib_ros.core.requests import ComponentSpec
    from randvib_ros.core.units import accel_to_g

    rows = []
    for name, fc, mu, nastran, present in TABLES_3_4:
        case = CASES[name]
        placement = PlacementSpec(case.node_id, case.direction, case.excitation)
        component = ComponentSpec(fc_hz=fc, mu=mu)
        paper = accel_to_g(evaluate_component(model, psd, dataclasses.replace(
            placement, modes=case.modes, method='paper'), component).sigma)
        modal = accel_to_g(evaluate_component(model, psd, placement, component).sigma)
        misprint = (name, fc, mu) in MISPRINTED_ROWS
        ok = bool(misprint or (abs(paper / present - 1) <= PRESENT_TOLERANCE
                               and abs(modal / nastran - 1) <= NASTRAN_TOLERANCE))
        rows.append({'case': name, 'fc_hz': fc, 'mu': mu, 'nastran_g': nastran,
                     'present_g': present, 'paper_method_g': paper, 'modal_method_g': modal,
                     'misprint': misprint, 'ok': ok})
    return rows


def direct_frf_rows(source: str, psd) -> list[dict]:
    """Each case at two tunings: 'modal' and 'paper' against the complete model's direct FRF."""
    import numpy as np

    from randvib_ros.core.analysis import evaluate_component
    from randvib_ros.core.damping import Damping
    from randvib_ros.core.excitation import parse_axis, parse_excitation
    from randvib_ros.core.placement import PlacementSpec
    from randvib_ros.core.reference import direct_response
    from randvib_ros.core.requests import ComponentSpec
    from randvib_ros.core.units import accel_to_g
    from randvib_ros.io.models import load_fe_model, load_model

    fe, model = load_fe_model(source), load_model(source)
    rows = []
    for case in CASES.values():
        axis = parse_axis(case.direction)
        dof = int(np.flatnonzero((fe.dof_node_ids == case.node_id) & (fe.dof_axes == axis))[0])
        for fc, mu in ((144.4, 0.01), (91.9, 0.001)):
            placement = PlacementSpec(case.node_id, case.direction, case.excitation)
            component = ComponentSpec(fc_hz=fc, mu=mu)
            modal = evaluate_component(model, psd, placement, component).sigma
            paper = evaluate_component(model, psd, dataclasses.replace(placement, method='paper'),
                                       component).sigma
            reference = direct_response(fe, dof, mu * model.total_mass, fc,
                                        parse_excitation(case.excitation, axis, model.axes)[0],
                                        Damping.constant(0.05))
            direct = np.sqrt(reference.mean_squares(psd)[0])
            ok = bool(abs(modal / direct - 1) <= DIRECT_TOLERANCE
                      and (abs(paper / direct - 1) <= 0.01
                           or abs(accel_to_g(paper - direct)) <= 0.01))
            rows.append({'case': case.name, 'fc_hz': fc, 'mu': mu,
                         'direct_g': accel_to_g(direct), 'modal_g': accel_to_g(modal),
                         'paper_g': accel_to_g(paper), 'ok': ok})
    return rows
