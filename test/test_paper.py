"""The paper's Tables 3 and 4 (golden data with provenance: randvib_ros.validation)."""

import pytest
from specs import specs

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.units import accel_to_g
from randvib_ros.validation import (
    CASES,
    MISPRINTED_ROWS,
    NASTRAN_TOLERANCE,
    PRESENT_TOLERANCE,
    TABLES_3_4,
    direct_frf_rows,
    table_1_rows,
    table_3_4_rows,
)

ROWS = [row for row in TABLES_3_4 if row[:3] not in MISPRINTED_ROWS]


def request(name, fc, mu):
    case = CASES[name]
    return dict(node_id=case.node_id, direction=case.direction, excitation=case.excitation,
                fc_hz=fc, mu=mu)


@pytest.mark.parametrize('name, fc, mu, nastran, present', ROWS)
def test_paper_method_with_paper_modes_matches_present_column(truss, paper_psd, name, fc, mu,
                                                               nastran, present):
    load = evaluate_component(truss, paper_psd, *specs(modes=CASES[name].modes, method='paper',
                                                       **request(name, fc, mu)))
    assert accel_to_g(load.sigma) == pytest.approx(present, rel=PRESENT_TOLERANCE)


@pytest.mark.parametrize('name, fc, mu, nastran, present', ROWS)
def test_modal_method_with_all_modes_matches_nastran(truss, paper_psd, name, fc, mu, nastran,
                                                     present):
    load = evaluate_component(truss, paper_psd, *specs(**request(name, fc, mu)))
    assert accel_to_g(load.sigma) == pytest.approx(nastran, rel=NASTRAN_TOLERANCE)


def test_misprinted_row_is_about_one_g_lower():
    # Table 3, case B, 191.6 Hz, mu = 0.01 prints 11.60 / 11.62 g; every method gives ~10.6 g.
    (name, fc, mu), = MISPRINTED_ROWS
    from randvib_ros.core.psd import preset_psd
    from randvib_ros.io.models import load_model
    load = evaluate_component(load_model(), preset_psd('paper'), *specs(**request(name, fc, mu)))
    assert accel_to_g(load.sigma) == pytest.approx(10.60, abs=0.05)


def test_validation_report_passes(truss, paper_psd):
    assert all(r['ok'] for r in table_1_rows(truss))
    rows = table_3_4_rows(truss, paper_psd)
    assert len(rows) == 40 and all(r['ok'] for r in rows)
    assert sum(r['misprint'] for r in rows) == 1


def test_validation_direct_frf_rows_pass(paper_psd):
    rows = direct_frf_rows('builtin:paper_truss', paper_psd)
    assert {r['case'] for r in rows} == set('ABCDEF') and all(r['ok'] for r in rows)
