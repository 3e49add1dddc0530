"""The multi-agent RL view of the simulator: a PettingZoo ``ParallelEnv``.

Agents, one per decision stage of PROBLEM.md section 3:

* ``order``: opens one pending order at a station with a free slot;
* ``tote``: sends one tote to a station (retrieval or transfer) or back to storage;
* ``robot``: gives one idle robot one tote move that waits for a robot.

Each agent sees up to ``k_candidates`` candidate actions built from the state with a
:class:`~simulator.draft.DecisionDraft`, ranked by a cheap score; action ``0`` is "no
action" (always valid), action ``i`` is candidate ``i - 1``. The mask marks the valid ones.

Step semantics: one env step is one sub-decision at the current decision epoch. The three
actions are applied in the order order -> tote -> robot into one draft; each choice is
first checked against its agent's candidates recomputed on the draft as the earlier agents
left it, and a choice no longer among them (say, a return of a tote that the order just
opened needs) counts as no action. A masked action is an error (``ValueError``). The draft's decision is then submitted
and the next step stays at the same epoch. When no agent acted, the simulation runs to
the next epoch. The episode terminates when the warehouse is finished; it is truncated
at ``max_steps``, or when no agent acted while nothing is scheduled (a stall).

Reward: one shared team reward, minus the tote journeys completed during the step, so the
undiscounted return of an episode is ``-z_final``.

Features are normalised to [0, 1]. They live in the small pure functions below, each
taking a draft and returning ranked :class:`Candidate` rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium
import numpy as np
from pettingzoo.utils.env import ParallelEnv

from . import instances
from .draft import DecisionDraft
from .model import STORAGE, Instance, System
from .physics import manhattan_m
from .policies.common import fcfs_key, nearest_tote, plan
from .state import ToteState, WarehouseState
from .warehouse import Simulation, Stall

AGENTS = ("order", "tote", "robot")
N_FEATURES = 6  # per candidate
N_GLOBAL = 9  # global features at the head of state()
QTY_SCALE = 30.0  # units: the largest tote of the generator
TIME_SCALE_S = 3600.0  # sim time t is encoded as t / (t + scale)
WAIT_SCALE_S = 600.0


@dataclass(frozen=True, slots=True)
class Candidate:
    key: tuple[str, str]  # (order, station), (tote, dest) or (robot, tote)
    rank: tuple  # lower first
    features: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Scales:
    """Instance-wide normalisers."""

    dist_m: float  # Manhattan span of the floor
    levels: int
    robots: int
    totes: int
    orders: int

    @classmethod
    def of(cls, instance: Instance) -> Scales:
        lay = instance.layout
        xs = [0.0, (lay.bays - 1) * lay.pitch_m] + [s.x_m for s in lay.stations] + [r.x_m for r in instance.robots]
        ys = [0.0, (lay.aisles - 1) * lay.pitch_m] + [s.y_m for s in lay.stations] + [r.y_m for r in instance.robots]
        span = (max(xs) - min(xs)) + (max(ys) - min(ys))
        return cls(max(span, 1.0), max(lay.levels - 1, 1), len(instance.robots), len(instance.totes), max(len(instance.orders), 1))


def _squash(x: float, scale: float) -> float:
    return x / (x + scale)


# ------------------------------------------------------------------ candidates


def order_candidates(draft: DecisionDraft, sc: Scales) -> list[Candidate]:
    """(pending order, station with a free slot); affinity 2 per SKU supplied there, 1 per SKU needed."""
    state = draft.state
    out = []
    for station in state.stations.values():
        free = draft.free_slots(station)
        if free <= 0:
            continue
        supplied = draft.supplied_skus(station)
        for order in draft.pending_orders():
            skus = [sku for sku, units in order.remaining.items() if units > 0]
            affinity = sum(2 if sku in supplied else 1 if draft.need(station, sku) > 0 else 0 for sku in skus)
            features = (
                affinity / (2.0 * max(len(skus), 1)),
                len(skus) / 10.0,
                sum(order.remaining.values()) / QTY_SCALE,
                order.order.priority / 2.0,
                _squash(max(state.now - order.order.arrival_s, 0.0), WAIT_SCALE_S),
                free / station.spec.slots,
            )
            out.append(Candidate((order.id, station.id), (-affinity, fcfs_key(order), station.id), features))
    return sorted(out, key=lambda c: c.rank)


def _tote_candidate(state: WarehouseState, sc: Scales, tote: ToteState, dest: str, gap: int) -> Candidate:
    origin = state.place_of(tote)
    dest_place = tote.home if dest == STORAGE else dest
    dist = manhattan_m(state.point_of(origin), state.point_of(dest_place))
    kind = 2 if dest == STORAGE else 0 if tote.where == "station" else 1  # transfer, retrieval, return
    level = 0 if isinstance(origin, str) else origin[2]
    features = (dist / sc.dist_m, level / sc.levels, tote.qty / QTY_SCALE, float(kind == 0), float(kind == 2), gap / QTY_SCALE)
    return Candidate((tote.id, dest), (kind, dist, tote.id, dest), features)


def tote_candidates(draft: DecisionDraft, sc: Scales) -> list[Candidate]:
    """Deliveries for uncovered demand (nearest stored tote, or a spare tote elsewhere) and returns.

    Ranked transfers first (a transfer saves a return and a retrieval), then retrievals,
    then returns; nearer first within each kind.
    """
    state = draft.state
    spare = {sid: draft.leaving_candidates(s) for sid, s in state.stations.items()}
    out = []
    for station in state.stations.values():
        if draft.buffer_room(station) <= 0:
            continue
        for sku, gap in sorted(draft.uncovered(station).items()):
            tote = nearest_tote(draft, sku, station.spec.point)
            if tote is not None:
                out.append(_tote_candidate(state, sc, tote, station.id, gap))
            for sid, totes in spare.items():
                if sid != station.id:
                    out.extend(_tote_candidate(state, sc, t, station.id, gap) for t in totes if t.sku == sku and t.qty > 0)
    for totes in spare.values():
        out.extend(_tote_candidate(state, sc, t, STORAGE, 0) for t in totes)
    return sorted(out, key=lambda c: c.rank)


def robot_candidates(draft: DecisionDraft, sc: Scales) -> list[Candidate]:
    """(idle robot, tote move waiting for a robot), nearest load point first."""
    state = draft.state
    out = []
    for rid in draft.idle_robots():
        pos = state.robots[rid].pos
        for tid, move in draft.waiting_moves.items():
            origin, dest = draft.endpoints(move)
            to_origin = manhattan_m(pos, state.point_of(origin))
            tote = state.totes[tid]
            features = (
                to_origin / sc.dist_m,
                manhattan_m(state.point_of(origin), state.point_of(dest)) / sc.dist_m,
                (0 if isinstance(origin, str) else origin[2]) / sc.levels,
                float(move.dest == STORAGE),
                float(tote.where == "station" and move.dest != STORAGE),
                tote.qty / QTY_SCALE,
            )
            out.append(Candidate((rid, tid), (to_origin, rid, tid), features))
    return sorted(out, key=lambda c: c.rank)


CANDIDATES = {"order": order_candidates, "tote": tote_candidates, "robot": robot_candidates}


def apply_candidate(agent: str, draft: DecisionDraft, key: tuple[str, str]) -> None:
    if agent == "order":
        draft.open(*key)
    elif agent == "tote":
        draft.move(*key)
    else:
        plan(draft, key[0], [key[1]])


def encode(cands: list[Candidate], k: int) -> dict[str, np.ndarray]:
    """The top ``k`` candidates as one flat feature vector, zero-padded, and the action mask."""
    obs = np.zeros((k, N_FEATURES), dtype=np.float32)
    for i, c in enumerate(cands[:k]):
        obs[i] = c.features
    mask = np.zeros(k + 1, dtype=np.int8)
    mask[: 1 + min(len(cands), k)] = 1
    return {"observation": np.clip(obs, 0.0, 1.0).reshape(-1), "action_mask": mask}


def global_features(state: WarehouseState, sc: Scales) -> np.ndarray:
    stations = list(state.stations.values())
    open_orders = sum(len(s.open_orders) for s in stations)
    values = [
        _squash(state.now, TIME_SCALE_S),
        len(state.pending) / sc.orders,
        open_orders / sc.orders,
        state.orders_done / sc.orders,
        len(state.idle_robots) / max(sc.robots, 1),
        state.totes_away / max(sc.totes, 1),
        _squash(len(state.unassigned), max(sc.robots, 1)),
        float(np.mean([s.free_slots / s.spec.slots for s in stations])),
        float(np.mean([max(s.buffer_room, 0) / s.spec.buffer for s in stations])),
    ]
    return np.clip(np.asarray(values, dtype=np.float32), 0.0, 1.0)


# ------------------------------------------------------------------ the env


class WarehouseParallelEnv(ParallelEnv):
    metadata = {"name": "olsf_warehouse_v0", "render_modes": []}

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
            raise ValueError(f"render_mode {render_mode!r} is not supported; render_modes: {self.metadata['render_modes']}")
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
        obs_box = gymnasium.spaces.Box(0.0, 1.0, (k_candidates * N_FEATURES,), np.float32)
        mask_box = gymnasium.spaces.Box(0, 1, (k_candidates + 1,), np.int8)
        self.observation_spaces = {a: gymnasium.spaces.Dict({"observation": obs_box, "action_mask": mask_box}) for a in AGENTS}
        self.action_spaces = {a: gymnasium.spaces.Discrete(k_candidates + 1) for a in AGENTS}
        self.state_space = gymnasium.spaces.Box(0.0, 1.0, (N_GLOBAL + len(AGENTS) * k_candidates * N_FEATURES,), np.float32)
        self.sim: Simulation | None = None

    def observation_space(self, agent: str) -> gymnasium.spaces.Dict:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return self.action_spaces[agent]

    # ------------------------------------------------------------ episode

    def reset(self, seed: int | None = None, options: dict | None = None):
        seed = 0 if seed is None else seed
        inst = self.fixed_instance if self.fixed_instance is not None else instances.generate(self.instance_name, self.system, seed)
        self.sim = Simulation(inst, None, seed=seed)
        self._scales = Scales.of(inst)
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
            cand = chosen[agent]
            if cand is not None and any(c.key == cand.key for c in CANDIDATES[agent](draft, self._scales)):
                apply_candidate(agent, draft, cand.key)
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

    def _chosen(self, agent: str, action) -> Candidate | None:
        a = int(action)
        if not self.action_spaces[agent].contains(a) or self._masks[agent][a] == 0:
            raise ValueError(f"agent {agent!r}: action {a} is not valid (mask {self._masks[agent].tolist()})")
        return None if a == 0 else self._cands[agent][a - 1]

    # ------------------------------------------------------------ views

    def candidate_keys(self, agent: str) -> list[tuple[str, str]]:
        """What actions 1.. mean now: (order, station), (tote, dest) or (robot, tote)."""
        return [c.key for c in self._cands[agent]]

    @property
    def z(self) -> int:
        """Tote journeys completed so far."""
        return self.sim.recorder.z

    def _observe(self) -> None:
        draft = DecisionDraft(self.sim.state)
        self._cands = {agent: CANDIDATES[agent](draft, self._scales)[: self.k] for agent in AGENTS}
        self._encoded = {agent: encode(self._cands[agent], self.k) for agent in AGENTS}
        self._masks = {agent: self._encoded[agent]["action_mask"] for agent in AGENTS}

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        return {agent: {k: v.copy() for k, v in self._encoded[agent].items()} for agent in self.agents}

    def _infos(self) -> dict[str, dict]:
        info = {"sim_time": self.sim.state.now, "z": self.z, "steps": self._steps, "stalled": self._stalled}
        return {agent: dict(info) for agent in self.agents}

    def state(self) -> np.ndarray:
        parts = [global_features(self.sim.state, self._scales)] + [self._encoded[a]["observation"] for a in AGENTS]
        return np.concatenate(parts).astype(np.float32)

    def render(self) -> None:
        return None

    def close(self) -> None:
        self.sim = None
