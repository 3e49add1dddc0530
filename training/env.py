"""The multi-agent RL view of the simulator: a PettingZoo ``ParallelEnv``.

Candidates, features and masks come from the one feature-and-mask module
(:mod:`olsf.features`, through the live-draft builders of :mod:`olsf.features.online`); this module
only chooses which stage subproblem each agent faces, pads its observation to a fixed
size and applies the chosen row. Agents, one per decision stage of docs/problem.md section 3:

* ``order``: the first station (by id) with a free slot; the order subproblem over the
  pending orders, first come first served, the later stations' free slots as the later
  bins (``close_allowed=True``). Row ``i > 0`` opens that order there.
* ``tote``: the first uncovered (station, SKU) demand (stations by id, with buffer room;
  SKUs sorted) that a stored tote can serve; the tote subproblem over the stored totes of
  the SKU, the waiting orders' units as later demand. Row ``i > 0`` sends that tote there.
  A demand no stored tote serves is skipped: it waits for a return rather than block the
  demands after it.
* ``robot``: the moves waiting for a robot as tasks, the idle robots; the robot
  subproblem with one pickup per route (``trip_limit=1``), whose current robot is the
  first idle one by id. Row ``i > 0`` gives that robot that tote move.

Returns: after the agents' actions, every step sends home each tote that
``DecisionDraft.leaving_candidates`` lists (no open order, this step's too, needs it),
unless it has units of a SKU that orders waiting for a slot need and its station still has
buffer room (R3's return rule with C-SGH's hold). So tote decisions are deliveries only,
and every episode can finish.

Row 0 is the stage's "no action", valid where the features module's mask says (the env
adds no mask rule of its own, so a head trained here learns the module's masks): the order
agent may pass only where the waiting orders fit the later stations' free slots
(``close_allowed``), the tote agent never while it has a demand, the robot agent never
while a move waits for an idle robot (``trip_limit``). An agent with nothing to
decide sees row 0 alone, valid, with zero features, so no row set is ever fully masked;
the simulation advances when a step decides nothing.

Observation of an agent whose stage has ``F`` continuous features per row (the stage
module's ``N_FEATURES``), with ``k = k_candidates``: ``"observation"``, float32 of shape
``((k + 1) * (F + 1),)``, row ``r`` at ``[r * (F + 1), (r + 1) * (F + 1))`` holding ``kind``
(0 no action, then the stage's candidate kinds) and the ``F`` raw features (unbounded: the
model standardises them); ``"action_mask"``, int8 of ``k + 1``. Rows past the subproblem's
are zero and masked. ``candidate_keys(agent)`` says what rows 1.. mean; ``view(agent).obs``
is the module's unpadded :class:`~olsf.features.Observation`.

``state()``: :data:`GLOBAL` (raw counts and the time in seconds), then the three padded
observations in agent order.

Step semantics: one env step is one sub-decision per agent at the current decision epoch.
The three actions are applied in the order order -> tote -> robot into one draft; each
choice is first checked against its agent's view recomputed on the draft as the earlier
agents left it, and a choice no longer among its valid rows (say, the order just opened
put a new demand first) counts as no action. A masked action is an error
(``ValueError``). The draft's decision, returns included, is then submitted and the next
step stays at the same epoch. When the decision is empty, the simulation runs to the next
epoch. The episode terminates when the warehouse is finished; it is truncated at
``max_steps``, or when nothing was decided while nothing is scheduled (a stall).

Reward: one shared team reward, minus the tote journeys completed during the step, so the
undiscounted return of an episode is ``-z_final``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import gymnasium
import numpy as np
from pettingzoo.utils.env import ParallelEnv

from olsf.features import STAGES, Observation
from olsf.features import order as order_stage
from olsf.features import robot as robot_stage
from olsf.features import tote as tote_stage
from olsf.features.online import (
    LiveMove,
    order_subproblem,
    robot_subproblem,
    tote_subproblem,
    waiting_demand,
)
from olsf.simulator import instances
from olsf.simulator.domain import STORAGE, Instance, System
from olsf.simulator.draft import DecisionDraft
from olsf.simulator.routing import plan_route
from olsf.simulator.simulation import Simulation, Stall
from olsf.simulator.state import WarehouseState, fcfs_key

AGENTS = STAGES
N_FEATURES = {"order": order_stage.N_FEATURES, "tote": tote_stage.N_FEATURES, "robot": robot_stage.N_FEATURES}
GLOBAL = ("now_s", "pending", "open", "done", "idle_robots", "totes_away", "moves_waiting", "free_slots", "buffer_room")


@dataclass(frozen=True, slots=True)
class View:
    """One agent's sub-decision on a draft: the features module's observation, if any, and
    the env's key of each row after row 0: (order, station), (tote, station) or (robot, tote)."""

    obs: Observation | None  # None: nothing to decide
    keys: tuple = ()

    def valid(self) -> set:
        return set() if self.obs is None else {key for key, ok in zip(self.keys, self.obs.mask[1:]) if ok}


def _stations(draft: DecisionDraft):
    return sorted(draft.state.stations.values(), key=lambda s: s.id)


def order_view(draft: DecisionDraft, k: int) -> View:
    free = [s for s in _stations(draft) if draft.free_slots(s) > 0]
    if not free:
        return View(None)
    station, pool = free[0], sorted(draft.pending_orders(), key=fcfs_key)
    obs = order_subproblem(draft, station, pool, [draft.free_slots(s) for s in free[1:]], close_allowed=True).observe(k)
    return View(obs, tuple((oid, station.id) for oid in obs.keys[1:]))


def tote_view(draft: DecisionDraft, k: int) -> View:
    later = waiting_demand(draft)
    for station in _stations(draft):
        if draft.buffer_room(station) <= 0:
            continue
        for sku, gap in sorted(draft.uncovered(station).items()):
            stored = draft.available(sku)
            if stored:
                obs = tote_subproblem(draft, station, sku, gap, stored, later.get(sku, 0)).observe(k)
                return View(obs, tuple((tid, station.id) for tid in obs.keys[1:]))
    return View(None)


def robot_view(draft: DecisionDraft, k: int) -> View:
    state = draft.state
    tasks = [LiveMove(state, state.totes[tid], move.dest, existing=True) for tid, move in draft.waiting_moves.items()]
    sub = robot_subproblem(draft, draft.idle_robots(), tasks, trip_limit=1)
    if sub.done:  # no idle robot or no waiting move
        return View(None)
    obs = sub.observe(k)
    return View(
        obs, tuple((sub.current.id, tasks[i].tote.id) for _, i in obs.keys[1:])
    )  # pickups only: nothing on board


VIEWS = {"order": order_view, "tote": tote_view, "robot": robot_view}


def apply_key(agent: str, draft: DecisionDraft, key: tuple[str, str]) -> None:
    if agent == "order":
        draft.open(*key)
    elif agent == "tote":
        draft.move(*key)
    else:
        plan_route(draft, key[0], [key[1]])


def send_home(draft: DecisionDraft) -> None:
    """The env's return rule (module docstring)."""
    wanted = waiting_demand(draft)
    for station in _stations(draft):
        hold = draft.buffer_room(station) > 0
        for tote in draft.leaving_candidates(station):
            if not (hold and tote.qty > 0 and wanted.get(tote.sku, 0) > 0):
                draft.move(tote.id, STORAGE)


def pad(view: View, n_features: int, k: int) -> dict[str, np.ndarray]:
    """A view as the fixed-size PettingZoo observation of the module docstring."""
    rows = np.zeros((k + 1, n_features + 1), dtype=np.float32)
    mask = np.zeros(k + 1, dtype=np.int8)
    if view.obs is None:
        mask[0] = 1
    else:
        n = len(view.obs)
        rows[:n, 0] = view.obs.kind
        rows[:n, 1:] = view.obs.cont
        mask[:n] = view.obs.mask
    return {"observation": rows.reshape(-1), "action_mask": mask}


def global_counts(state: WarehouseState) -> np.ndarray:
    """The figures named by :data:`GLOBAL`, raw."""
    stations = list(state.stations.values())
    return np.array(
        [
            state.now,
            len(state.pending),
            sum(len(s.open_orders) for s in stations),
            state.orders_done,
            len(state.idle_robots),
            state.totes_away,
            len(state.unassigned),
            sum(s.free_slots for s in stations),
            sum(max(s.buffer_room, 0) for s in stations),
        ],
        dtype=np.float32,
    )


def _unbounded(size: int) -> gymnasium.spaces.Box:
    return gymnasium.spaces.Box(-np.inf, np.inf, (size,), np.float32)  # raw features: the model standardises


# ------------------------------------------------------------------ the env


class WarehouseParallelEnv(ParallelEnv):
    metadata: ClassVar[dict] = {"name": "olsf_warehouse_v1", "render_modes": []}

    def __init__(
        self,
        instance_name: str = "S-3",
        system: System = "hai",
        *,
        instance: Instance | None = None,
        k_candidates: int = 16,
        max_steps: int = 5000,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported; render_modes: {self.metadata['render_modes']}"
            )
        if k_candidates < 1 or max_steps < 1:
            raise ValueError("k_candidates and max_steps must be at least 1")
        self.instance_name = instance_name
        self.system = system
        self.fixed_instance = instance
        self.k = k_candidates
        self.max_steps = max_steps
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        rows = k_candidates + 1
        width = {a: rows * (N_FEATURES[a] + 1) for a in AGENTS}
        mask_box = gymnasium.spaces.Box(0, 1, (rows,), np.int8)
        self.observation_spaces = {
            a: gymnasium.spaces.Dict({"observation": _unbounded(width[a]), "action_mask": mask_box}) for a in AGENTS
        }
        self.action_spaces = {a: gymnasium.spaces.Discrete(rows) for a in AGENTS}
        self.state_space = _unbounded(len(GLOBAL) + sum(width.values()))
        self.sim: Simulation | None = None

    def observation_space(self, agent: str) -> gymnasium.spaces.Dict:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return self.action_spaces[agent]

    # ------------------------------------------------------------ episode

    def reset(self, seed: int | None = None, options: dict | None = None):
        seed = 0 if seed is None else seed
        inst = (
            self.fixed_instance
            if self.fixed_instance is not None
            else instances.generate(self.instance_name, self.system, seed)
        )
        self.sim = Simulation(inst, None, seed=seed)
        self._steps = 0
        self._stalled = False
        self.agents = list(self.possible_agents)
        if not self.sim.next_epoch():  # nothing to decide at all
            self.agents = []
        self._observe()
        return self._observations(), self._infos()

    def step(self, actions: dict[str, int]):
        if not self.agents:
            raise RuntimeError("step() after the episode ended; call reset()")
        chosen = {agent: self._chosen(agent, actions.get(agent, 0)) for agent in AGENTS}
        z_before = self.z
        draft = DecisionDraft(self.sim.state)
        for agent in AGENTS:
            key = chosen[agent]
            if key is not None and key in VIEWS[agent](draft, self.k).valid():
                apply_key(agent, draft, key)
        send_home(draft)
        decision = draft.decision()
        terminated = truncated = False
        if not decision.empty:
            self.sim.submit(decision)
        elif self.sim.idle_without_events:
            truncated = self._stalled = True
        else:
            try:
                terminated = not self.sim.next_epoch()
            except Stall:
                truncated = self._stalled = True
        self._steps += 1
        truncated = truncated or (not terminated and self._steps >= self.max_steps)
        reward = float(z_before - self.z)
        self._observe()
        agents = self.agents
        obs, infos = self._observations(), self._infos()
        if terminated or truncated:
            self.agents = []
        return (
            obs,
            dict.fromkeys(agents, reward),
            dict.fromkeys(agents, terminated),
            dict.fromkeys(agents, truncated),
            infos,
        )

    def _chosen(self, agent: str, action) -> tuple[str, str] | None:
        a = int(action)
        mask = self._padded[agent]["action_mask"]
        if not self.action_spaces[agent].contains(a) or mask[a] == 0:
            raise ValueError(f"agent {agent!r}: action {a} is not valid (mask {mask.tolist()})")
        return None if a == 0 else self._views[agent].keys[a - 1]

    # ------------------------------------------------------------ views

    def candidate_keys(self, agent: str) -> list[tuple[str, str]]:
        """What actions 1.. mean now: (order, station), (tote, station) or (robot, tote)."""
        return list(self._views[agent].keys)

    def view(self, agent: str) -> View:
        """The agent's current view, with the features module's unpadded observation."""
        return self._views[agent]

    @property
    def z(self) -> int:
        """Tote journeys completed so far."""
        return self.sim.recorder.z

    def _observe(self) -> None:
        draft = DecisionDraft(self.sim.state)
        self._views = {agent: VIEWS[agent](draft, self.k) for agent in AGENTS}
        self._padded = {agent: pad(self._views[agent], N_FEATURES[agent], self.k) for agent in AGENTS}
        self._global = global_counts(self.sim.state)

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        return {agent: {k: v.copy() for k, v in self._padded[agent].items()} for agent in self.agents}

    def _infos(self) -> dict[str, dict]:
        info = {"sim_time": self.sim.state.now, "z": self.z, "steps": self._steps, "stalled": self._stalled}
        return {agent: dict(info) for agent in self.agents}

    def state(self) -> np.ndarray:
        return np.concatenate([self._global] + [self._padded[a]["observation"] for a in AGENTS])

    def render(self) -> None:
        return None

    def close(self) -> None:
        self.sim = None
