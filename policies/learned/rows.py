"""The learned stages as stepped choosers of the epoch pipeline: rows to be chosen.

Each yields the features module's subproblems (:mod:`olsf.features.actions`) and takes
the chosen row's key. The ``bq`` choosers answer them with an ONNX head; the RL env
(:mod:`olsf.training.env`) hands them to its agents, so a policy trained in the env acts
on exactly the decisions ``bq`` makes online.
"""

from __future__ import annotations

from collections.abc import Generator

from olsf.features.actions import hold_steps, order_steps, robot_steps, tote_steps
from olsf.features.hold import HoldSubproblem
from olsf.features.online import LiveMove, lacking_units, robot_subproblem, waiting_demand
from olsf.features.robot import RobotSubproblem
from olsf.features.tote import ToteSubproblem
from olsf.policies.pipeline import Demand, Epoch, ScoredMove
from olsf.simulator.domain import Instance
from olsf.simulator.state import StationState, ToteState


class _Rows:
    def reset(self, instance: Instance, seed: int) -> None:
        pass


class OrderRows(_Rows):
    """Which pool order fills the next free slot of each station (by id)."""

    stage = "order"

    def steps(self, epoch: Epoch) -> Generator:
        yield from order_steps(epoch.draft, epoch.pool)


class ToteRows(_Rows):
    """Which tote serves a demand: a stored one, or a transfer from another station."""

    stage = "tote"

    def reset(self, instance: Instance, seed: int) -> None:
        self._epoch: Epoch | None = None

    def later_units(self, epoch: Epoch, sku: str) -> int:
        """Units of ``sku`` the orders still waiting for a slot need (computed once per epoch)."""
        if self._epoch is not epoch:
            self._epoch, self._waiting = epoch, waiting_demand(epoch.draft)
        return self._waiting.get(sku, 0)

    def steps(self, epoch: Epoch, demand: Demand) -> Generator[ToteSubproblem, str, ToteState | None]:
        transfers = transfers_in(demand)
        if not transfers and not demand.stored:
            return None
        later = self.later_units(epoch, demand.sku)
        tid = yield from tote_steps(
            epoch.draft, demand.station, demand.sku, demand.gap, list(demand.stored), transfers, later
        )
        return None if tid is None else epoch.state.totes[tid]

    def subproblem(self, epoch: Epoch, demand: Demand) -> ToteSubproblem | None:
        """The subproblem :meth:`steps` yields for ``demand`` (None where it asks nothing)."""
        return next(self.steps(epoch, demand), None)


def transfers_in(demand: Demand) -> list[ToteState]:
    """The spare totes at other stations that could serve ``demand``."""
    return [t for t in demand.transfers if t.station != demand.station.id and t.qty > 0]


class HoldRows(_Rows):
    """Whether a tote no open order needs stays at its station."""

    stage = "hold"

    def reset(self, instance: Instance, seed: int) -> None:
        self._epoch: Epoch | None = None

    def steps(self, epoch: Epoch, station: StationState, tote: ToteState) -> Generator[HoldSubproblem, str, bool]:
        if self._epoch is not epoch:  # once per epoch: the tote stage is over when holds are asked
            self._epoch = epoch
            self._waiting, self._lacking = waiting_demand(epoch.draft), lacking_units(epoch.draft)
        popularity = epoch.popularity
        return (
            yield from hold_steps(
                epoch.draft,
                station,
                tote,
                pool_orders=epoch.pool_demand.get(tote.sku, 0),
                seen_share=popularity.orders.get(tote.sku, 0) / max(popularity.seen, 1),
                waiting=self._waiting,
                lacking=self._lacking,
            )
        )

    def subproblem(self, epoch: Epoch, station: StationState, tote: ToteState) -> HoldSubproblem:
        """The subproblem :meth:`steps` yields for ``tote``."""
        return next(self.steps(epoch, station, tote))


class RobotRows(_Rows):
    """The idle robots' next trips over the task list, stop by stop, up to capacity."""

    stage = "robot"

    def steps(self, epoch: Epoch, robots: list[str], tasks: list[ScoredMove]) -> Generator:
        yield from robot_steps(epoch.draft, robots, live_moves(epoch, tasks))

    def subproblem(self, epoch: Epoch, robots: list[str], tasks: list[ScoredMove]) -> RobotSubproblem:
        """The subproblem :meth:`steps` starts from (its task ``i`` is ``tasks[i]``), to step apart from the draft."""
        return robot_subproblem(epoch.draft, robots, live_moves(epoch, tasks))


def live_moves(epoch: Epoch, tasks: list[ScoredMove]) -> list[LiveMove]:
    state = epoch.state
    return [LiveMove(state, t.tote, t.dest, existing=t.existing) for t in tasks]
