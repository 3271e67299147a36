"""The core's two request objects from one set of fields, as tests write a request."""

from randvib_ros.core.placement import PlacementSpec
from randvib_ros.core.requests import ComponentSpec


def specs(*, fc_hz, mu=None, component_mass=None, **placement):
    """(PlacementSpec, ComponentSpec) of a request: f_c [Hz], mu [-] or mass [kg], placement."""
    return (PlacementSpec(**placement),
            ComponentSpec(fc_hz=fc_hz, mu=mu, component_mass=component_mass))
