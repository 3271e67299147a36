"""Compiling, or loading from numba's cache, the core's kernels before the first request."""

from __future__ import annotations

import warnings

import numpy as np

from randvib_ros.core.analysis import evaluate_assembly, evaluate_component
from randvib_ros.core.errors import RandvibWarning
from randvib_ros.core.extraction import extract_modes
from randvib_ros.core.placement import PlacementCache, PlacementSpec
from randvib_ros.core.psd import PsdSpec
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.sweep import sweep_component
from randvib_ros.core.truss import assemble_truss, paper_truss


def warm_up() -> None:
    """
    Compile, or load from numba's on-disk cache, every kernel evaluations and sweeps run.

    Evaluations, assemblies and sweeps of the paper truss on a flat and a sloped PSD, by
    'modal' and 'paper', take each compiled path with the argument types of a real request.
    The node calls it at start-up so that its first request is answered at full speed;
    `make setup` calls it after installing, since compiling everything takes tens of
    seconds, once per installation, and loading it from the cache about half a second.
    """
    model = extract_modes(assemble_truss(paper_truss()), source='warm-up').model
    flat = PsdSpec(np.array([1.0, 500.0]), np.ones(2))
    sloped = PsdSpec(np.array([1.0, 20.0, 500.0]), np.array([1.0, 2.0, 2.0]))
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RandvibWarning)
        for psd in (flat, sloped):
            placements = PlacementCache(model, psd, capacity=2)
            for method in ('modal', 'paper'):
                placement = PlacementSpec(node_id=8, direction='x', method=method)
                evaluate_component(model, psd, placement, ComponentSpec(fc_hz=100.0, mu=1e-3),
                                   placements=placements)
                sweep_component(model, psd, placement, fc_hz=[50.0, 100.0], mu=[1e-3])
                evaluate_assembly(model, psd, [
                    (placement, ComponentSpec(fc_hz=100.0, mu=1e-3)),
                    (PlacementSpec(node_id=7, direction='x', method=method),
                     ComponentSpec(fc_hz=150.0, mu=1e-3))], placements=placements)
