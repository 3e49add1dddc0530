"""The multi-agent RL view of the simulator: a PettingZoo AEC env that is the epoch pipeline.

An episode runs the simulator in external mode. At every decision epoch the env runs the
same epoch pipeline (:mod:`olsf.policies.pipeline`) that ``bq`` runs online, with the
learned stages' stepped choosers (:mod:`olsf.policies.learned.rows`) in all four places;
wherever the pipeline asks for a row, the agent of that stage acts. So the env steps
through exactly the decisions the online policy makes, and a policy trained here is the
one benchmarked (``tests/test_env.py`` drives the env with
the shipped heads and gets ``bq``'s trace, byte for byte).

* Agents: ``order`` (which (pool order, station with free slots) pair fills the next
  slot), ``tote`` (which stored tote, or spare tote at another station, serves one
  uncovered demand, or none), ``hold`` (whether a tote no open order needs stays at its
  station or goes home), ``robot`` (the next stop of the robot with the earliest clock: a
  pickup up to capacity, a drop, or the end of its trip). Turn-based: ``agent_selection``
  is the agent asked; epochs where nobody is asked run by themselves.
* Observation of the asked agent, for its stage's ``F`` features per row and ``k`` rows
  (``k`` per stage, by default the feature module's; the robot agent has ``capacity`` more
  rows, for the drops the bound never cuts): ``"observation"``, float32 of shape
  ``((k + 1) * (F + 1),)``, row ``r`` holding ``kind`` then the ``F`` raw features (the
  model standardises them); ``"action_mask"``, int8 of ``k + 1`` (robot: ``k + 1 + capacity``). Rows past the
  subproblem's are zero and masked. ``observe(agent)`` for an agent not asked now returns
  its last observation. ``ask`` is the current :class:`~olsf.policies.pipeline.Ask`, whose
  ``sub.observe(k)`` is the unpadded observation.
* Action: a row index; a masked row is an error (``ValueError``).
* Reward, shared by the team: at reservation time, minus the tote moves the epoch's
  decision commits (retrievals, returns, transfers: each becomes exactly one tote
  journey), given on the step that completes the decision. An episode that finishes has
  rewards summing to ``-z_final`` exactly.
* ``state()``: the centralized critic's view, fixed size (:func:`global_state`), padded to
  ``max_stations`` and ``max_robots``. Actors see only arrived orders (the features
  module never reads others); the critic also sees how many orders are still to come
  (not which), the one privileged figure. docs/simulator.md lists the fields.

Instances: ``instance_name`` drawn from the ``reset`` seed on ``profile`` (``family``: the seed's
member of the profile family), or one fixed ``instance``. The stages no agent plays decide
as C-SGH on ``params``.

The episode terminates when the warehouse is finished; it is truncated after
``max_steps`` agent steps, or when the simulation stalls. ``trace=True`` records the
simulator's trace (``env.sim.write_trace``).
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any, ClassVar

import gymnasium
import numpy as np
from pettingzoo import AECEnv

from olsf.features.spec import STAGE_FEATURES
from olsf.policies.compose import compose
from olsf.policies.csgh_params import Preset
from olsf.policies.pipeline import Ask, EpochPipeline
from olsf.simulator import instances, profiles
from olsf.simulator.defaults import ROBOT_SPECS
from olsf.simulator.domain import Decision, Instance, System
from olsf.simulator.simulation import Simulation, Stall
from olsf.simulator.state import WarehouseState
from olsf.stages.spec import STAGE_NAMES, check_subset

#: every stage is an agent the env can have
AGENTS = STAGE_NAMES
#: the global part of ``state()``, then per station ``STATION_FIELDS``, per robot ``ROBOT_FIELDS``, the asked agent
GLOBAL_FIELDS = (
    "now_h", "all_arrived", "orders_to_come", "pending", "pending_lines", "pending_units", "pending_skus",
    "open", "done", "moves_waiting", "totes_away", "totes_on_robots",
)  # fmt: skip
STATION_FIELDS = ("real", "free_slots", "buffer_room", "present", "inbound", "open_orders", "open_units", "uncovered")
ROBOT_FIELDS = ("real", "x_m", "y_m", "idle", "onboard", "stops_left")


def env_pipeline(params: Preset | None = None, agents: tuple[str, ...] = AGENTS) -> EpochPipeline:
    """The pipeline the env runs: the learned stages' rows for ``agents``, C-SGH's choosers
    for the other stages (as ``bq(stages=agents)``); the pool and task values on C-SGH's
    tuned setting by default."""
    return compose("env", params=params, rows=agents)


def pad(obs, n_features: int, n_rows: int) -> dict[str, np.ndarray]:
    """A features observation (or None: nothing asked) as the fixed-size PettingZoo observation."""
    rows = np.zeros((n_rows, n_features + 1), dtype=np.float32)
    mask = np.zeros(n_rows, dtype=np.int8)
    if obs is None:
        mask[0] = 1
    else:
        n = len(obs)
        rows[:n, 0] = obs.kind
        rows[:n, 1:] = obs.cont
        mask[:n] = obs.mask
    return {"observation": rows.reshape(-1), "action_mask": mask}


def global_state(state: WarehouseState, orders_total: int, max_stations: int, max_robots: int) -> np.ndarray:
    """The critic's view (module docstring): global figures, then stations and robots by id,
    padded. ``orders_total``: the shift's orders, arrived or not (a critic trains centrally
    and may know how many are to come; no actor, and no policy, sees it)."""
    pending = list(state.pending.values())
    skus = {sku for o in pending for sku in o.remaining}
    stations = sorted(state.stations.values(), key=lambda s: s.id)
    robots = sorted(state.robots.values(), key=lambda r: r.id)
    head = [
        state.now / 3600.0,
        float(state.all_arrived),
        orders_total - state.orders_arrived,
        len(pending),
        sum(len(o.remaining) for o in pending),
        sum(sum(o.remaining.values()) for o in pending),
        len(skus),
        sum(len(s.open_orders) for s in stations),
        state.orders_done,
        len(state.unassigned),
        state.totes_away,
        sum(len(r.onboard) for r in robots),
    ]
    station_rows = np.zeros((max_stations, len(STATION_FIELDS)), np.float32)
    for i, s in enumerate(stations[:max_stations]):
        uncovered = state.uncovered(s)
        station_rows[i] = [
            1.0,
            s.free_slots,
            s.buffer_room,
            len(s.present),
            len(s.inbound),
            len(s.open_orders),
            sum(s.need.values()),
            len(uncovered),
        ]
    robot_rows = np.zeros((max_robots, len(ROBOT_FIELDS)), np.float32)
    for i, r in enumerate(robots[:max_robots]):
        robot_rows[i] = [1.0, r.pos[0], r.pos[1], float(r.idle), len(r.onboard), len(r.plan)]
    return np.concatenate([np.array(head, np.float32), station_rows.ravel(), robot_rows.ravel()])


def _unbounded(size: int) -> gymnasium.spaces.Box:
    return gymnasium.spaces.Box(-np.inf, np.inf, (size,), np.float32)  # raw features: the model standardises


class WarehouseEnv(AECEnv):
    metadata: ClassVar[dict] = {"name": "olsf_warehouse_v2", "render_modes": [], "is_parallelizable": False}

    def __init__(
        self,
        instance_name: str = "S-3",
        system: System = "hai",
        *,
        instance: Instance | None = None,
        profile: str = "default",
        k: dict[str, int] | None = None,
        params: Preset | None = None,
        max_stations: int | None = None,
        max_robots: int | None = None,
        max_steps: int = 100_000,
        trace: bool = False,
        render_mode: str | None = None,
        agents: tuple[str, ...] = AGENTS,
    ):
        super().__init__()
        self.learned = check_subset(agents, "agents")
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported; render_modes: []")
        self.k = {**{a: spec.k for a, spec in STAGE_FEATURES.items()}, **(k or {})}
        if min(self.k.values()) < 1 or max_steps < 1:
            raise ValueError("every k and max_steps must be at least 1")
        if instance is None and instance_name not in instances.SIZES:
            raise ValueError(f"unknown instance set {instance_name!r}; known: {instances.KNOWN}")
        self.instance_name, self.system, self.fixed_instance = instance_name, system, instance
        self.profile = profiles.check_spec(profile)
        if instance is None:
            size = instances.SIZES[instance_name]
            self.max_stations, self.max_robots = max_stations or size.stations, max_robots or size.robots
        else:
            self.max_stations = max_stations or len(instance.layout.stations)
            self.max_robots = max_robots or len(instance.robots)
        self.params = params
        self.max_steps = max_steps
        self.trace = trace
        self.render_mode = render_mode
        self.possible_agents = list(self.learned)
        self.agents: list[str] = []
        # candidates beyond the bound k: a robot's drops (never cut, up to its capacity)
        capacity = (instance.robot_model if instance is not None else ROBOT_SPECS[system]).capacity
        self.rows: dict[str, int] = {a: self.k[a] + 1 + (capacity if a == "robot" else 0) for a in AGENTS}
        width = {a: self.rows[a] * (STAGE_FEATURES[a].n_features + 1) for a in AGENTS}
        self.observation_spaces: dict[str, gymnasium.spaces.Dict] = {
            a: gymnasium.spaces.Dict(
                {
                    "observation": _unbounded(width[a]),
                    "action_mask": gymnasium.spaces.Box(0, 1, (self.rows[a],), np.int8),
                }
            )
            for a in AGENTS
        }
        self.action_spaces: dict[str, gymnasium.spaces.Discrete] = {
            a: gymnasium.spaces.Discrete(self.rows[a]) for a in AGENTS
        }
        n_state = len(GLOBAL_FIELDS) + self.max_stations * len(STATION_FIELDS) + self.max_robots * len(ROBOT_FIELDS)
        self.state_space = _unbounded(n_state + len(AGENTS))
        self.sim: Simulation | None = None
        self.ask: Ask | None = None

    def observation_space(self, agent: str) -> gymnasium.spaces.Dict:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return self.action_spaces[agent]

    # ------------------------------------------------------------ episode

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        seed = 0 if seed is None else seed
        instance = self.fixed_instance or instances.generate(
            self.instance_name, self.system, seed, profiles.member_for(self.profile, seed)
        )
        self.pipeline = env_pipeline(self.params, self.learned)
        self.pipeline.reset(instance, seed)
        self.sim = Simulation(instance, None, seed=seed, trace=self.trace)
        self.agents = list(self.possible_agents)
        self.rewards = dict.fromkeys(self.agents, 0.0)
        self._cumulative_rewards = dict.fromkeys(self.agents, 0.0)
        self.terminations = dict.fromkeys(self.agents, False)
        self.truncations = dict.fromkeys(self.agents, False)
        self.infos: dict[str, dict[str, Any]] = {a: {} for a in self.agents}
        self._padded = {a: pad(None, STAGE_FEATURES[a].n_features, self.rows[a]) for a in self.agents}
        self._run: Generator[Ask, object, Decision] | None = None
        self._steps = 0
        self.moves_committed = 0
        self.agent_selection = self.agents[0]
        self._advance(None)

    def step(self, action) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        a = int(action)
        obs = self._obs
        if not 0 <= a < len(obs) or not obs.mask[a]:
            raise ValueError(
                f"agent {agent!r}: action {a} is not valid (mask {self._padded[agent]['action_mask'].tolist()})"
            )
        self._cumulative_rewards[agent] = 0.0
        self._steps += 1
        self._advance(obs.keys[a])

    def _advance(self, key) -> None:
        """Send ``key`` to the pipeline (None: start), run on to the next ask or the episode's end."""
        self.rewards = dict.fromkeys(self.agents, 0.0)
        reward, ended, truncated = 0.0, False, False
        while True:
            if self._run is None:
                try:
                    if not self.simulation.next_epoch():
                        ended = True
                        break
                except Stall:
                    truncated = True
                    break
                self._run = self.pipeline.run(self.simulation.state)
                key = None
            try:
                self.ask = self._run.send(key)
                break
            except StopIteration as done:
                self._run = None
                decision = done.value
                reward -= len(decision.tote_moves)
                self.moves_committed += len(decision.tote_moves)
                self.simulation.submit(decision)
        truncated = truncated or (not ended and self._steps >= self.max_steps)
        for a in self.agents:
            self.rewards[a] = reward
            self.infos[a] = {"sim_time": self.simulation.state.now, "moves": self.moves_committed, "steps": self._steps}
        if ended or truncated:
            self.ask = None
            self.terminations = dict.fromkeys(self.agents, ended)
            self.truncations = dict.fromkeys(self.agents, truncated)
        else:
            ask = self.ask
            assert ask is not None  # the loop above ends at an ask unless the episode ended
            self.agent_selection = ask.stage
            self._obs = ask.sub.observe(self.k[ask.stage])
            stage = ask.stage
            self._padded[stage] = pad(self._obs, STAGE_FEATURES[stage].n_features, self.rows[stage])
        self._accumulate_rewards()

    # ------------------------------------------------------------ views

    @property
    def asked_observation(self):
        """The asked agent's unpadded features observation (None once the episode is over)."""
        return None if self.ask is None else self._obs

    def observe(self, agent: str) -> dict[str, np.ndarray]:
        return {name: value.copy() for name, value in self._padded[agent].items()}

    def state(self) -> np.ndarray:
        asked = np.zeros(len(AGENTS), np.float32)
        if self.ask is not None:
            asked[AGENTS.index(self.ask.stage)] = 1.0
        sim = self.simulation
        return np.concatenate(
            [global_state(sim.state, len(sim.instance.orders), self.max_stations, self.max_robots), asked]
        )

    @property
    def z(self) -> int:
        """Tote journeys completed so far."""
        return self.simulation.recorder.z

    def render(self) -> None:
        return None

    @property
    def simulation(self) -> Simulation:
        """The episode's simulation (from ``reset`` to ``close``)."""
        if self.sim is None:
            raise RuntimeError("no episode: reset() starts one")
        return self.sim

    def close(self) -> None:
        self.sim = None
