"""The batched sweep engine against the single-point path, and its refined envelopes."""

import numpy as np
import pytest

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.errors import InputError, RandvibWarning
from randvib_ros.core.placement import PlacementSpec, resolve_placement
from randvib_ros.core.psd import preset_psd
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.sweep import (
    SweepCancelled,
    component_mean_squares,
    sweep_component,
)

FC = np.geomspace(20, 500, 23)
MU = [1e-4, 1e-2, 0.2]


@pytest.mark.parametrize('method', ['modal', 'paper', 'receptance'])
@pytest.mark.parametrize('psd_name', ['paper', 'gevs-qual'])
def test_batch_equals_single_point_path(truss, method, psd_name):
    psd = preset_psd(psd_name)
    grid = sweep_component(truss, psd, PlacementSpec(node_id=11, direction='y', excitation='y',
                                                     method=method), fc_hz=FC, mu=MU)
    for i, j in [(0, 0), (1, 11), (2, 22), (1, 5)]:
        single = evaluate_component(truss, psd, PlacementSpec(node_id=11, direction='y',
                                                              excitation='y', method=method),
                                                ComponentSpec(fc_hz=FC[j], mu=MU[i]))
        assert grid.sigma[i, j] == pytest.approx(single.sigma, rel=1e-9)
        assert grid.miles_sigma[i, j] == pytest.approx(single.miles_sigma, rel=1e-12)


@pytest.mark.parametrize('workers', [1, 2])
def test_chunking_does_not_change_numbers(truss, paper_psd, monkeypatch, workers):
    import randvib_ros.core.sweep as sweep

    where = resolve_placement(truss, paper_psd, PlacementSpec(node_id=8, direction='x'))
    masses, fc = np.full(len(FC), 0.5), FC
    whole = component_mean_squares(where, paper_psd, masses, fc)
    monkeypatch.setattr(sweep, 'CHUNK_BYTES', 1)          # one point per chunk
    monkeypatch.setattr(sweep, 'WORKERS', workers)
    monkeypatch.setattr(sweep, 'MIN_POINTS_PER_WORKER', 1)
    calls = []
    parts = component_mean_squares(where, paper_psd, masses, fc,
                                   progress=lambda d, t: calls.append((d, t)) or True)
    np.testing.assert_allclose(parts, whole, rtol=1e-13)
    assert calls == [(k, len(FC)) for k in range(1, len(FC) + 1)]   # in order, every chunk


@pytest.mark.parametrize('workers', [1, 2])
def test_progress_can_cancel(truss, paper_psd, monkeypatch, workers):
    import randvib_ros.core.sweep as sweep

    monkeypatch.setattr(sweep, 'CHUNK_BYTES', 1)
    monkeypatch.setattr(sweep, 'WORKERS', workers)
    monkeypatch.setattr(sweep, 'MIN_POINTS_PER_WORKER', 1)
    with pytest.raises(SweepCancelled, match='sweep cancelled after 3 of 69 points'):
        sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'), fc_hz=FC,
                        mu=MU, progress=lambda done, total: done < 3)


def test_envelope_is_refined_beyond_the_grid(truss, paper_psd):
    coarse = sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                             fc_hz=np.geomspace(100, 200, 6), mu=[1e-3])
    assert coarse.envelope_sigma[0] > coarse.sigma[0].max()
    # The refined maximum is a maximum: nearby f_c give less, to the stated 0.1 %.
    peak = coarse.envelope_fc_hz[0]
    around = [evaluate_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                                 ComponentSpec(mu=1e-3, fc_hz=peak * (1 + d))).sigma
              for d in (-3e-3, 3e-3)]
    assert max(around) <= coarse.envelope_sigma[0]
    fine = sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                           fc_hz=np.geomspace(140, 150, 2001), mu=[1e-3])
    assert coarse.envelope_fc_hz[0] == pytest.approx(fine.envelope_fc_hz[0], rel=1e-3)
    assert coarse.envelope_sigma[0] == pytest.approx(fine.sigma[0].max(), rel=1e-6)


def test_zero_mass_gives_the_decoupled_limit(truss, paper_psd):
    where = resolve_placement(truss, paper_psd, PlacementSpec(node_id=8, direction='x'))
    limit = component_mean_squares(where, paper_psd, [0.0], [144.4])[0]
    receptance = PlacementSpec(node_id=8, direction='x', method='receptance')
    tiny = component_mean_squares(resolve_placement(truss, paper_psd, receptance),
                                  paper_psd, [1e-9], [144.4])[0]
    assert limit == pytest.approx(tiny, rel=1e-6)


def test_sweep_validates_every_point(truss, paper_psd):
    with pytest.raises(InputError, match=r'fc_hz must be finite and positive '
                                         r'\[Hz\], got -5.0'):
        sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                        fc_hz=[10, -5, 20], mu=[0.01])
    with pytest.raises(InputError, match=r'mu must be in \(0, 1\] \[-\], got nan'):
        sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'), fc_hz=[10],
                        mu=[0.01, np.nan])
    with pytest.raises(InputError, match='exactly one of the two'):
        sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'), fc_hz=[10])
    with pytest.warns(RandvibWarning, match='outside the PSD band'):
        sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                        fc_hz=[100, 900], mu=[0.01])


def test_receptance_agrees_with_the_separately_damped_complete_model(truss_fe, truss,
                                                                      paper_psd):
    from randvib_ros.core.damping import Damping
    from randvib_ros.core.reference import direct_response

    dof = int(np.flatnonzero((truss_fe.dof_node_ids == 8) & (truss_fe.dof_axes == 0))[0])
    where = resolve_placement(truss, paper_psd, PlacementSpec(node_id=8, direction='x',
                                                              method='receptance'))
    for fc, mu in [(144.4, 1e-6), (91.9, 0.01), (458.0, 0.05), (22.5, 0.3)]:
        mass = mu * truss.total_mass
        got = component_mean_squares(where, paper_psd, [mass], [fc])[0]
        reference = direct_response(truss_fe, dof, mass, fc, np.array([1.0, 0, 0]),
                                    Damping.constant(0.05), damping_model='separate')
        assert got == pytest.approx(reference.mean_squares(paper_psd, rtol=1e-11)[0], rel=1e-6)


def test_damping_models_differ_by_about_one_percent(truss, paper_psd):
    modal = sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'), fc_hz=FC,
                            mu=[1e-3, 1e-2])
    receptance = sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x',
                                                                 method='receptance'),
                                                   fc_hz=FC, mu=[1e-3, 1e-2])
    ratio = receptance.envelope_sigma / modal.envelope_sigma
    assert np.all(np.abs(ratio - 1) < 0.03) and np.any(np.abs(ratio - 1) > 1e-3)


def test_a_sweep_larger_than_the_limit_is_refused_up_front(truss, paper_psd):
    with pytest.raises(InputError, match=r'sweep must have at most 1000 points \(fc_hz x mu\), '
                                         r"got '2000 \(1000 x 2\)'"):
        sweep_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                        fc_hz=np.geomspace(1, 500, 1000), mu=[0.1, 0.2], max_points=1000)
