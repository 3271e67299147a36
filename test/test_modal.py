"""FE assembly and fixed-base modes: Table 1, case A's numbers, and modal identities."""

import numpy as np
import pytest

from randvib_ros.core.errors import InputError, ModelError
from randvib_ros.core.extraction import extract_modes
from randvib_ros.core.modal import parse_mode_spec, select_modes
from randvib_ros.core.truss import Truss, assemble_truss, paper_truss
from randvib_ros.validation import CASE_A_MODE_3, CASES, TABLE_1


def test_paper_truss_mass_and_dofs(truss_fe, truss):
    assert truss_fe.stiffness.shape == (28, 28)
    assert int((~truss_fe.grounded).sum()) == 24
    assert truss.total_mass == pytest.approx(2700 * 1e-3 * (18 + 6 * np.sqrt(2)), rel=1e-12)
    assert truss.total_mass == pytest.approx(71.51, abs=0.005)
    assert truss.axes == (0, 1)


@pytest.mark.parametrize('mode, freq, pct_x, pct_y', TABLE_1)
def test_table_1(truss, mode, freq, pct_x, pct_y):
    percent = 100 * truss.effective_mass[mode - 1] / truss.total_mass
    assert truss.frequencies_hz[mode - 1] == pytest.approx(freq, rel=1e-3)
    assert percent[0] == pytest.approx(pct_x, abs=0.05)
    assert percent[1] == pytest.approx(pct_y, abs=0.05)


def test_case_a_mode_3(truss, paper_psd):
    from randvib_ros.core.estimates import light_component_asymptote
    from randvib_ros.core.units import accel_to_g

    dof = truss.dof_index(8, 0)
    phi = truss.shapes[dof, 2]
    assert abs(phi) == pytest.approx(CASE_A_MODE_3['mount_shape_abs'], abs=5e-5)
    assert truss.effective_mass[2, 0] == pytest.approx(CASE_A_MODE_3['effective_mass_kg'],
                                                       abs=0.005)
    asymptote = light_component_asymptote(truss.frequencies_hz[2], phi,
                                          truss.participation[2, 0],
                                          paper_psd(truss.frequencies_hz[2]), 0.05, 3)
    assert accel_to_g(asymptote.mount_rms) == pytest.approx(CASE_A_MODE_3['sigma_yc_g'], abs=0.005)


def test_modes_are_mass_and_stiffness_orthonormal(truss_fe, truss):
    free = ~truss_fe.grounded
    k = truss_fe.stiffness.toarray()[np.ix_(free, free)]
    m = truss_fe.mass.toarray()[np.ix_(free, free)]
    phi = truss.shapes
    omega2 = (2 * np.pi * truss.frequencies_hz) ** 2
    np.testing.assert_allclose(phi.T @ m @ phi, np.eye(24), atol=1e-12)
    np.testing.assert_allclose(phi.T @ k @ phi / omega2[:, None], np.eye(24), atol=1e-9)


def test_effective_masses_sum_to_free_mass(truss_fe, truss):
    # All modes kept: sum of l^2 = R^T M_ii R, the mass off the supports (66.9 kg).
    free = ~truss_fe.grounded
    m_ii = truss_fe.mass.toarray()[np.ix_(free, free)]
    for axis in (0, 1):
        r = (truss_fe.dof_axes[free] == axis).astype(float)
        assert truss.effective_mass[:, axis].sum() == pytest.approx(r @ m_ii @ r, rel=1e-12)
    assert truss.effective_mass[:, 0].sum() == pytest.approx(66.90, abs=0.01)


def test_rigid_translation_is_stress_free(truss_fe):
    for axis in (0, 1):
        rigid = (truss_fe.dof_axes == axis).astype(float)
        assert np.abs(truss_fe.stiffness @ rigid).max() < 1e-3   # vs entries of order 1e8


def test_consistent_mass_moves_mode_2():
    consistent = extract_modes(assemble_truss(paper_truss(), lumped_mass=False)).model
    assert consistent.frequencies_hz[1] == pytest.approx(96.7, abs=0.1)


def test_modal_share_of_a_rigid_translation():
    # t = Phi l: exactly the rigid translation with lumped masses; consistent bar masses
    # couple the free DOFs to the supports (M_ir != 0), which moves t off 1, well inside the
    # bound that check_modal_model puts on it.
    from randvib_ros.core.modal import MAX_MODAL_RIGID_SUM

    for lumped in (True, False):
        model = extract_modes(assemble_truss(paper_truss(), lumped_mass=lumped)).model
        own_axis = model.shapes @ model.participation
        along = own_axis[np.arange(len(own_axis)), model.dof_axes]
        if lumped:
            np.testing.assert_allclose(along, 1.0, atol=1e-9)
        else:
            assert 0.9 < along.min() < 1.0 < along.max() < 1.3 < MAX_MODAL_RIGID_SUM


def test_spatial_truss_tripod():
    # A tetrahedron: three pinned base nodes, one free apex with 3 DOFs.
    coordinates = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 1.0]])
    members = np.array([[0, 3], [1, 3], [2, 3]])
    fixed = np.array([[True] * 3] * 3 + [[False] * 3])
    tripod = Truss(np.arange(1, 5), coordinates, members, np.full(3, 1e-4), np.full(3, 2e11),
                   np.full(3, 7800.0), fixed)
    model = extract_modes(assemble_truss(tripod)).model
    assert model.mode_count == 3 and model.axes == (0, 1, 2)
    # The apex carries half of each bar's mass: the modes carry all of it in each axis.
    apex_mass = 7800 * 1e-4 * tripod.member_lengths().sum() / 2
    np.testing.assert_allclose(model.effective_mass.sum(axis=0), apex_mass, rtol=1e-12)


def test_auto_rule_gives_table_2(truss):
    expected = {'A': [2, 3, 7, 8, 9], 'B': [1, 2, 4, 5], 'C': [1, 2, 3, 4, 5, 7, 8, 9]}
    for name in 'ABCDEF':
        case = CASES[name]
        axis = 'xyz'.index(case.direction)
        excitation = np.eye(3)[['xyz'.index(case.excitation)]]
        got = select_modes(truss, 'auto', axis, excitation, band_limit_hz=500.0).numbers
        assert got == expected[{'D': 'A', 'E': 'B', 'F': 'C'}.get(name, name)]


def test_selection_reports_left_out_mass(truss):
    selection = select_modes(truss, [3], 0, np.eye(3)[[0]])
    assert selection.numbers == [3]
    assert selection.excluded_effective_mass[0] == pytest.approx(
        truss.effective_mass[:, 0].sum() - truss.effective_mass[2, 0])


def test_mode_spec_parsing():
    assert parse_mode_spec('1-3,7') == [1, 2, 3, 7]
    assert parse_mode_spec(' AUTO ') == 'auto'
    assert parse_mode_spec('') == 'all'
    with pytest.raises(InputError, match=r"modes must be .* got 'one'"):
        parse_mode_spec('one')
    with pytest.raises(InputError, match=r"^modes ranges must run from low to high, got "
                                         r"reversed range '5-1'$"):
        parse_mode_spec('5-1')
    with pytest.raises(InputError, match=r"got reversed range '9-7' in '1-3,9-7'$"):
        parse_mode_spec('1-3,9-7')


@pytest.mark.parametrize('spec', [[0], [25], []])
def test_mode_numbers_out_of_range(truss, spec):
    with pytest.raises(InputError, match=r'modes must be 1-based mode numbers from 1 to 24'):
        select_modes(truss, spec, 0, np.eye(3)[[0]])


def test_unknown_and_constrained_nodes(truss):
    with pytest.raises(InputError, match=r'node_id must be a free node of the model \(2-13\), '
                                         r'got 99'):
        truss.dof_index(99, 0)
    with pytest.raises(InputError, match=r'node_id must be a free node .* got 1$'):
        truss.dof_index(1, 0)            # a support


def test_direction_the_model_lacks(truss):
    with pytest.raises(InputError, match=r"direction must be one of the free axes of node 8 "
                                         r"\(xy\), got 'z'"):
        truss.dof_index(8, 2)


def test_unrestrained_structure_is_refused():
    free_truss = paper_truss()
    loose = Truss(free_truss.node_ids, free_truss.coordinates, free_truss.members,
                  free_truss.area, free_truss.youngs_modulus, free_truss.density,
                  np.zeros_like(free_truss.fixed))
    with pytest.raises(ModelError, match='grounded DOF'):
        extract_modes(assemble_truss(loose))
