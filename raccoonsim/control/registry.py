"""The policies by name (``policy.kind``): an explicit registry, not an if-chain."""

from __future__ import annotations

from ..schema.scenario import Policy as PolicyParams
from .oracle import Oracle
from .periodic_sweep import PeriodicSweep
from .protocol import PolicyBase
from .shade_map import ShadeMap
from .stationary import Stationary
from .sts import PaperSTS

#: every policy, by its ``policy.kind``
POLICIES: dict[str, type[PolicyBase]] = {"paper_sts": PaperSTS, "stationary": Stationary,
                                         "periodic_sweep": PeriodicSweep, "oracle": Oracle, "shade_map": ShadeMap}


def needs_world(kind: str) -> bool:
    """Whether the policy ``kind`` reads the true world (the oracle): the engine hands it a World."""
    return bool(getattr(POLICIES[kind], "needs_world", False))


def needs_clock(kind: str) -> bool:
    """Whether the policy ``kind`` reads the clock and the computed sun (shade_map): it gets a Clock."""
    return bool(getattr(POLICIES[kind], "needs_clock", False))


def make_policy(params: PolicyParams, length_m: float, start_m: float, world=None, clock=None) -> PolicyBase:
    """The policy named by ``params.kind`` (a registry, not an if-chain).

    ``world`` (a :class:`raccoonsim.control.protocol.World`, the true field) is given only to a policy
    that ``needs_world`` (the oracle), ``clock`` (a :class:`raccoonsim.control.protocol.Clock`) only to
    one that ``needs_clock``; every other policy sees only its own readings.
    """
    cls = POLICIES[params.kind]
    for needed, handle, what in ((needs_world(params.kind), world, "World"), (needs_clock(params.kind), clock, "Clock")):
        if needed:
            if handle is None:
                raise ValueError(f"policy {params.kind!r} needs a {what} handle")
            return cls(params, length_m, start_m, handle)
    return cls(params, length_m, start_m)
