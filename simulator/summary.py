"""The summary of one episode (docs/problem.md section 4) as one typed value.

``Simulation.run()`` returns a :class:`Summary`, so every reader names its fields as
attributes a type checker follows: a misspelt figure is a mypy error, not a ``KeyError``
at the end of a long shift. Where the summary leaves the process (``olsf simulate
--json``, the trace's summary line, ``olsf bench``'s rows) it goes through
:meth:`Summary.as_dict`, whose keys are the fields in the order declared here: that order
is the bytes of every written summary, so a new field goes at the end.

Units: seconds (``_s``), metres (``_m``), orders per hour (``_oph``), milliseconds
(``_ms``); seconds and metres are rounded to 3 decimals, utilisations and milliseconds to
4, throughput to 2 (:func:`olsf.simulator.metrics.summarize`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from olsf.simulator.domain import System


@dataclass(frozen=True, slots=True)
class Summary:
    instance: str
    """The instance's name."""
    system: System
    """The robot system the instance is for."""
    z_final: int
    """The objective: tote moves, ``retrievals + returns + transfers``."""
    retrievals: int
    """Journeys from storage to a station."""
    returns: int
    """Journeys from a station back to storage."""
    transfers: int
    """Journeys from one station to another."""
    lb_z: int
    """The lower bound on ``z_final`` (:func:`olsf.simulator.metrics.lb_z`)."""
    z_over_lb: float | None
    """``z_final / lb_z``, 4 decimals; ``None`` when ``lb_z`` is 0."""
    orders: int
    """Orders in the instance."""
    orders_done: int
    """Orders done by the episode's end."""
    makespan_s: float
    """When the last order was done, seconds."""
    end_s: float
    """When the episode ended (the last tote stored), seconds."""
    throughput_oph: float
    """``orders_done / makespan_s x 3600``, orders per hour; 0 when ``makespan_s`` is 0."""
    cycle_p50_s: float
    """Median order cycle time, arrival to done, seconds."""
    cycle_p95_s: float
    """95th percentile of the order cycle time, seconds."""
    robot_travel_m: float
    """Floor metres travelled by all robots together."""
    robot_utilisation: float
    """Robots' busy time (travel and handling) / (``end_s`` x robots)."""
    station_utilisation: float
    """Stations' busy time (presenting and picking) / (``end_s`` x stations)."""
    epochs: int
    """Decision epochs held."""
    decision_ms_p50: float
    """Median wall-clock policy time per decision, milliseconds."""
    decision_ms_p99: float
    """99th percentile of the policy time per decision, milliseconds."""
    decision_ms_mean: float
    """Mean policy time per decision, milliseconds."""

    def as_dict(self) -> dict[str, Any]:
        """The JSON form: every field, in declaration order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Summary:
        """A summary written by :meth:`as_dict` and read back (``olsf simulate --json``).
        Keys that are no field (the CLI's ``policy``, a remote run's ``fallbacks``) are left
        out; a missing field is a ``ValueError`` that names it."""
        names = [f.name for f in fields(cls)]
        missing = [name for name in names if name not in data]
        if missing:
            raise ValueError(f"summary: missing field {missing[0]!r}")
        return cls(**{name: data[name] for name in names})
