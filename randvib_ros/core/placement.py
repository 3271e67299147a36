"""
Where components are evaluated: the placement, resolved once, and its thread-safe cache.

A placement is a node, direction, base inputs, damping, mode selection and method on one
model under one PSD; everything about it that does not depend on the component (the kept
modes' shapes and participation, the bare structure's response) is formed once.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
import math
import threading

import numpy as np

from randvib_ros.core.coupled import CoupledSystem, bare_transfer
from randvib_ros.core.damping import DEFAULT_DAMPING_RATIO, Damping, as_damping
from randvib_ros.core.excitation import parse_axis, parse_excitation
from randvib_ros.core.methods import DEFAULT_METHOD, method_named
from randvib_ros.core.modal import ModalModel, ModeSelection, mode_choice, select_modes
from randvib_ros.core.psd import PsdSpec
from randvib_ros.core.spectral import ModalTransfer, response_psd, spectral_moment

KEYS_PER_ENTRY = 4
"""Spellings of a placement `PlacementCache` remembers per entry it keeps [-]."""

POINTS_PER_OCTAVE = 48
"""Density of the default output frequency grid [1/octave]."""


@dataclass(frozen=True)
class PlacementSpec:
    """
    Where a component sits and how the structure is excited, as asked.

    Attributes
    ----------
    node_id : int
        Structure node carrying the component.
    direction : str
        Component direction, 'x', 'y' or 'z'.
    excitation : str or sequence, optional
        Base input direction(s) (`randvib_ros.core.excitation.parse_excitation`); default
        along `direction`.
    damping : float, Damping or table
        Modal damping ratio [-] (`randvib_ros.core.damping.as_damping`).
    modes : str or sequence of int
        Structure modes kept, 'all', 'auto', 'N', '1-6,9' or 1-based numbers.
    method : str
        A name in `randvib_ros.core.methods.REGISTRY`.

    """

    node_id: int
    direction: str
    excitation: object = None
    damping: object = DEFAULT_DAMPING_RATIO
    modes: str | Sequence[int] = 'all'
    method: str = DEFAULT_METHOD


@dataclass(frozen=True)
class Placement:
    """
    Where and how components are evaluated: one node and direction of one structure.

    Attributes
    ----------
    node_id : int
        Structure node carrying the component.
    axis : int
        Component direction (0 = x, 1 = y, 2 = z).
    dof : int
        Row of the model's mode shapes for that node and axis.
    excitation : (n_inputs, 3) float
        Unit vectors of the uncorrelated base inputs.
    damping : Damping
        Modal damping.
    selection : ModeSelection
        Structure modes kept.
    method : str
        A name in `randvib_ros.core.methods.REGISTRY`.
    structure_freq_hz : (N,) float
        Kept fixed-base frequencies [Hz].
    mount_shapes : (N,) float
        Their shapes at the mounting DOF [kg^-1/2].
    participation : (N, n_inputs) float
        Their participation factors along each input, l R [kg^1/2].
    rigid_motion : (n_inputs,) float
        Mounting-DOF rigid-body motion per unit base motion [-].

    """

    node_id: int
    axis: int
    dof: int
    excitation: np.ndarray
    damping: Damping
    selection: ModeSelection
    method: str
    structure_freq_hz: np.ndarray
    mount_shapes: np.ndarray
    participation: np.ndarray
    rigid_motion: np.ndarray

    @property
    def structure(self) -> tuple:
        """(frequencies [Hz], mount shapes, participation, rigid motion) of the kept modes."""
        return (self.structure_freq_hz, self.mount_shapes, self.participation,
                self.rigid_motion)

    @cached_property
    def coupled_system(self) -> CoupledSystem:
        """The structure's side of the coupled eigenproblem here, formed once."""
        return CoupledSystem.of(*self.structure)


def default_output_grid(psd: PsdSpec) -> np.ndarray:
    """Log-spaced frequencies [Hz] over the PSD band, `POINTS_PER_OCTAVE` per octave."""
    f_lo, f_hi = psd.band_hz
    count = int(math.ceil(POINTS_PER_OCTAVE * math.log2(f_hi / f_lo))) + 1
    return np.geomspace(f_lo, f_hi, count)


def resolve_placement(model: ModalModel, psd: PsdSpec, spec: PlacementSpec) -> Placement:
    """Validate a placement's node, direction, excitation, damping, modes and method."""
    axis = parse_axis(spec.direction)
    dof = model.dof_index(int(spec.node_id), axis)
    inputs = parse_excitation(spec.excitation, axis, model.axes)
    method_named(spec.method)
    selection = select_modes(model, spec.modes, axis, inputs, psd.band_hz[1])
    keep = selection.indices
    return Placement(
        node_id=int(spec.node_id), axis=axis, dof=dof, excitation=inputs,
        damping=as_damping(spec.damping), selection=selection, method=spec.method,
        structure_freq_hz=model.frequencies_hz[keep], mount_shapes=model.shapes[dof, keep],
        participation=model.participation[keep] @ inputs.T, rigid_motion=inputs[:, axis])


@dataclass(frozen=True)
class BareResponse:
    """
    The mounting DOF of the bare structure (no component) under the PSD.

    Attributes
    ----------
    transfer : ModalTransfer
        Absolute acceleration per unit base acceleration, batch (n_inputs,) [-].
    mean_square : float
        Its mean square over the PSD, summed over the inputs [(m/s^2)^2].
    psd : (n,) float
        Its PSD on the PSD's default output grid [(m/s^2)^2/Hz] (read-only).

    """

    transfer: ModalTransfer
    mean_square: float
    psd: np.ndarray

    def psd_at(self, freq_hz: float, base_psd: PsdSpec) -> float:
        """Its PSD at one frequency `freq_hz` [Hz] under `base_psd` [(m/s^2)^2/Hz]."""
        return float(self.transfer.power(freq_hz).sum()) * base_psd(freq_hz)


def bare_response(placement: Placement, psd: PsdSpec, grid: np.ndarray,
                  input_psd: np.ndarray) -> BareResponse:
    """The bare mount's response at `placement` under `psd`, its PSD on `grid` [Hz]."""
    bare = bare_transfer(*placement.structure, placement.damping)
    return BareResponse(bare, float(spectral_moment(bare, psd).sum()),
                        _read_only(response_psd(bare, grid, input_psd)))


class PlacementCache:
    """
    Placements of one model under one PSD, each resolved once with its bare response.

    A server answers many requests at the same few nodes and directions: the placement's
    validation and mode selection and the bare structure's response are the same for all of
    them. Entries are kept least-recently-used first, at most `capacity`; safe to share
    between threads (entries are immutable, the arrays read-only).
    """

    def __init__(self, model: ModalModel, psd: PsdSpec, capacity: int = 256):
        self.model, self.psd, self.capacity = model, psd, capacity
        self.freq_hz = _read_only(default_output_grid(psd))
        """The default output grid [Hz]."""
        self.input_psd = _read_only(psd(self.freq_hz))
        """The base PSD on it [(m/s^2)^2/Hz]."""
        self._entries: OrderedDict = OrderedDict()
        self._keys: OrderedDict = OrderedDict()        # spec as asked -> `placement_key`
        self._lock = threading.Lock()

    def resolve(self, spec: PlacementSpec, keep: bool = True
                ) -> tuple[Placement, BareResponse]:
        """
        `resolve_placement` of `spec`, and the bare response there.

        `keep` False: resolved for one use, neither looked up nor kept (no key is formed).
        """
        key = self._key(spec) if keep else None
        with self._lock:
            entry = self._entries.get(key) if keep else None
            if entry is not None:
                self._entries.move_to_end(key)
                return entry
        placement = resolve_placement(self.model, self.psd, spec)
        entry = (placement, bare_response(placement, self.psd, self.freq_hz, self.input_psd))
        if not keep:
            return entry
        with self._lock:
            self._entries[key] = entry
            while len(self._entries) > self.capacity:
                self._entries.popitem(last=False)
        return entry

    def _key(self, spec: PlacementSpec) -> tuple:
        """
        `placement_key` of `spec`, remembered for the spec as written.

        Normalising a placement (parsing its excitation, damping and modes) costs about a
        third of a cached evaluation; a server sees the same few specs again and again. A spec
        with an unhashable field (a list of modes, a damping table) is normalised each time.
        """
        try:
            with self._lock:
                key = self._keys.get(spec)
        except TypeError:
            return placement_key(self.model, spec)
        if key is None:
            key = placement_key(self.model, spec)
            with self._lock:
                self._keys[spec] = key
                while len(self._keys) > KEYS_PER_ENTRY * self.capacity:
                    self._keys.popitem(last=False)
        return key


def placement_key(model: ModalModel, spec: PlacementSpec) -> tuple:
    """
    The placement fields in normal form: what `resolve_placement` depends on, as parsed.

    Two ways of writing one placement ('x' and ' X ', excitation '' and 'x' for a component
    along x, modes '1-3' and '3,2,1') give one key, and a key holds no text a request sent
    (only the validated method name): a cache keyed on it is bounded by the model, not by
    what callers write. Raises the `InputError` `resolve_placement` would.
    """
    axis = parse_axis(spec.direction)
    inputs = parse_excitation(spec.excitation, axis, model.axes)
    method_named(spec.method)
    ratio = as_damping(spec.damping)
    return (int(spec.node_id), axis, inputs.tobytes(), ratio.freq_hz.tobytes(),
            ratio.ratio.tobytes(), mode_choice(model, spec.modes), spec.method)


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array
