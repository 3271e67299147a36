"""Cross-method: the coupled method against the direct FRF of the complete FE model."""

from hypothesis import given, seed, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from specs import specs

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.damping import Damping
from randvib_ros.core.excitation import parse_excitation
from randvib_ros.core.placement import PlacementSpec
from randvib_ros.core.reference import direct_response
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.units import accel_to_g

FREE_NODES = list(range(2, 14))


def fe_dof(fe, node, axis):
    return int(np.flatnonzero((fe.dof_node_ids == node) & (fe.dof_axes == axis))[0])


@seed(7)
@settings(max_examples=25, deadline=None)
@given(node=st.sampled_from(FREE_NODES), axis=st.sampled_from([0, 1]),
       excitation=st.one_of(st.sampled_from(['x', 'y']),
                            st.tuples(st.floats(-1, 1), st.floats(-1, 1)).filter(
                                lambda v: abs(v[0]) + abs(v[1]) > 0.1)
                            .map(lambda v: f'{v[0]},{v[1]},0')),
       fc=st.floats(5.0, 495.0), mu=st.floats(1e-4, 0.1))
def test_modal_equals_direct_frf_and_paper_is_within_one_percent(truss_fe, truss, paper_psd,
                                                                 node, axis, excitation, fc,
                                                                 mu):
    direction = 'xy'[axis]
    modal = evaluate_component(truss, paper_psd, PlacementSpec(node_id=node, direction=direction,
                                                               excitation=excitation),
                                                 ComponentSpec(fc_hz=fc, mu=mu))
    paper = evaluate_component(truss, paper_psd,
                               PlacementSpec(node_id=node, direction=direction,
                                             excitation=excitation, method='paper'),
                                                 ComponentSpec(fc_hz=fc, mu=mu))
    vector = parse_excitation(excitation, axis, truss.axes)[0]
    reference = direct_response(truss_fe, fe_dof(truss_fe, node, axis), mu * truss.total_mass,
                                fc, vector, Damping.constant(0.05))
    component_ms, mount_ms = reference.mean_squares(paper_psd, rtol=1e-9)
    direct, direct_mount = np.sqrt(component_ms), np.sqrt(mount_ms)
    assert modal.sigma == pytest.approx(direct, rel=1e-6)
    assert modal.interface_sigma == pytest.approx(direct_mount, rel=1e-6)
    assert (abs(paper.sigma / direct - 1) <= 0.01
            or abs(accel_to_g(paper.sigma - direct)) <= 0.01)


def test_transfer_functions_agree_pointwise(truss_fe, truss, paper_psd):
    from randvib_ros.core.analysis import resolve_case
    from randvib_ros.core.methods import method_named

    case, _ = resolve_case(truss, paper_psd, PlacementSpec(node_id=11, direction='y',
                                                           excitation='x'),
                                             ComponentSpec(fc_hz=91.9, mu=0.05))
    (component, mount), _ = method_named(case.method).transfers(case)
    reference = direct_response(truss_fe, fe_dof(truss_fe, 11, 1), case.component_mass, 91.9,
                                np.array([1.0, 0.0, 0.0]), Damping.constant(0.05))
    f = np.geomspace(1, 500, 301)
    ref_component, ref_mount = reference.accelerations(f)
    np.testing.assert_allclose(component(f)[0], ref_component, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mount(f)[0], ref_mount, rtol=1e-9, atol=1e-12)


def test_truncation_changes_the_answer_by_what_the_modes_carry(truss, paper_psd):
    request = dict(node_id=8, direction='x', fc_hz=144.4, mu=0.01)
    all_modes = evaluate_component(truss, paper_psd, *specs(**request))
    mode_3 = evaluate_component(truss, paper_psd, *specs(modes=[3], **request))
    assert mode_3.modes_used == [3]
    assert mode_3.case.selection.excluded_effective_mass[0] == pytest.approx(66.90 - 55.34,
                                                                             abs=0.01)
    assert mode_3.sigma == pytest.approx(all_modes.sigma, rel=0.1)
    assert mode_3.sigma != pytest.approx(all_modes.sigma, rel=1e-3)


@pytest.mark.parametrize('node, axis, excitation', [(8, 0, 'x'), (11, 1, 'y'), (5, 0, 'y')])
def test_bare_mount_and_miles_against_the_complete_model(truss_fe, truss, paper_psd, node,
                                                         axis, excitation):
    from randvib_ros.core.estimates import miles_rms

    load = evaluate_component(truss, paper_psd, PlacementSpec(node_id=node, direction='xy'[axis],
                                                              excitation=excitation),
                                                ComponentSpec(fc_hz=144.4, mu=0.01))
    vector = parse_excitation(excitation, axis, truss.axes)[0]
    # A 1e-9 kg component does not load the structure: its mount moves as the bare one.
    bare = direct_response(truss_fe, fe_dof(truss_fe, node, axis), 1e-9, 144.4, vector,
                           Damping.constant(0.05))
    assert load.bare_sigma == pytest.approx(np.sqrt(bare.mean_squares(paper_psd)[1]), rel=1e-7)
    s_yc = abs(bare.accelerations([144.4])[1][0]) ** 2 * paper_psd(144.4)
    assert load.miles_sigma == pytest.approx(miles_rms(144.4, s_yc, 10.0), rel=1e-7)


@pytest.mark.parametrize('fc, mu, psd_name, damping', [
    (144.4, 1e-6, 'gevs-qual', 0.05),                      # the lightest, a sloped PSD
    (144.4, 1e-6, 'paper', 0.05),
    (60.0, 1.0, 'gevs-qual', 0.05),                        # as heavy as the structure
    (91.9, 0.01, 'paper', Damping(np.array([20.0, 500.0]), np.array([0.02, 0.08]))),
])
def test_modal_equals_direct_frf_at_the_ends_of_the_range(truss_fe, truss, fc, mu, psd_name,
                                                          damping):
    # The 1e-6 agreement holds for mu from 1e-6 to 1, for sloped PSDs (adaptive quadrature
    # there) and for a damping table (each coupled mode at the ratio of its own frequency).
    from randvib_ros.core.psd import preset_psd

    psd = preset_psd(psd_name)
    modal = evaluate_component(truss, psd, PlacementSpec(node_id=8, direction='x',
                                                         damping=damping), ComponentSpec(fc_hz=fc,
                                                                                         mu=mu))
    table = damping if isinstance(damping, Damping) else Damping.constant(damping)
    reference = direct_response(truss_fe, fe_dof(truss_fe, 8, 0), mu * truss.total_mass, fc,
                                np.array([1.0, 0.0, 0.0]), table)
    component_ms, mount_ms = reference.mean_squares(psd, rtol=1e-10)
    assert modal.sigma == pytest.approx(np.sqrt(component_ms), rel=1e-6)
    assert modal.interface_sigma == pytest.approx(np.sqrt(mount_ms), rel=1e-6)
