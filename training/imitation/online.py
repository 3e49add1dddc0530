"""Online expert data: C-SGH's own tote, hold and robot choices, labelled on the pipeline's rows.

A transfer and a hold have no exact stage optimum to imitate (the static tote stage has no
totes at stations, and keeping a tote trades a return now against a retrieval that may not
come), so these two heads imitate the tuned C-SGH online: episodes of ``csgh`` on training
instances whose tote and hold choosers build the very subproblem the ``bq`` heads see
(:mod:`olsf.policies.learned.rows`), label the row holding C-SGH's own choice, and carry on
with that choice. The robot head may learn either way (``--source``): from exact static
schedules, whose objective is the makespan of one wave, or here from C-SGH's matching on
live drafts, whose trips are the ones that keep tote moves low online (issue 27). C-SGH's
routes are replayed through the robot subproblem's time-ordered construction
(:func:`olsf.features.robot.in_time_order`, as the static expert's are), one label per
stop. With a learned pipeline acting (``acting``, the robot stage only), C-SGH plans its
trips on a fork of each decision's draft and labels them while the learned trips are
carried out: DAgger.

Layout: ``DIR/<system>/<stage>/{train,val}.npz`` (the samples, rows concatenated with
offsets) and ``DIR/<system>/manifest.json`` (sets, seeds, counts, command).
"""

from __future__ import annotations

import dataclasses
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import cast

import numpy as np
from tqdm import tqdm

from olsf.features import NO_ACTION
from olsf.features.actions import drive
from olsf.features.hold import HOLD, RETURN
from olsf.features.robot import in_time_order
from olsf.features.spec import STAGE_FEATURES
from olsf.policies.compose import compose
from olsf.policies.csgh import CSGHHold, CSGHRobot, CSGHTote
from olsf.policies.csgh_params import Preset, for_system, tuned_on
from olsf.policies.learned.model_store import DEFAULT_STORE
from olsf.policies.learned.rows import HoldRows, RobotRows, ToteRows
from olsf.policies.pipeline import Demand, Epoch, EpochPipeline, RobotChooser, ScoredMove
from olsf.policies.registry import PolicyOptions, make_policy
from olsf.simulator.domain import Instance, System
from olsf.simulator.instances import generate
from olsf.simulator.profiles import member_for
from olsf.simulator.simulation import Simulation
from olsf.simulator.state import StationState, ToteState
from olsf.training.imitation.replay import Samples

#: the stages whose imitation samples can be C-SGH's own choices online (their spec's ``sources``)
ONLINE_STAGES = tuple(name for name, spec in STAGE_FEATURES.items() if "online" in spec.sources)
FORMAT = "olsf-online-expert/1"


class _Labelling:
    """A C-SGH chooser that also records its choice as a sample on the features' rows."""

    def __init__(self, rows, expert, out: Samples):
        self.rows, self.expert, self.out, self.stage = rows, expert, out, rows.stage
        self.k = STAGE_FEATURES[self.stage].k
        self.seen: set[tuple] = set()

    def reset(self, instance: Instance, seed: int) -> None:
        self.rows.reset(instance, seed)
        self.expert.reset(instance, seed)

    def _label(self, steps, key) -> None:
        """Label every subproblem ``steps`` yields with ``key``; the episode goes on with
        C-SGH's own choice (the rows' answer is dropped)."""
        drive(steps, lambda sub: self._record(sub, key))

    def _record(self, sub, key):
        """One sample: ``sub``'s rows, ``key``'s row the target; ``key``."""
        obs = sub.observe(self.k)
        self.out.steps += 1
        rows = [0] if key == NO_ACTION else sub.targets(obs, [key])
        if obs.mask.sum() <= 1:
            self.out.forced += 1
        elif not rows or not obs.mask[rows].all():
            self.out.cut += 1  # cut by the top-k bound, or (no action) masked here
        else:
            target = np.zeros(len(obs), dtype=bool)
            target[rows] = True
            seen = (obs.cont.tobytes(), obs.kind.tobytes(), obs.mask.tobytes(), target.tobytes())
            if seen in self.seen:  # an unserved question asked again next epoch teaches nothing new
                self.out.repeated += 1
                return key
            self.seen.add(seen)
            for name, value in (("cont", obs.cont), ("kind", obs.kind), ("mask", obs.mask), ("target", target)):
                getattr(self.out, name).append(value)
        return key


class LabellingTote(_Labelling):
    def pick(self, epoch: Epoch, demand: Demand) -> ToteState | None:
        tote = self.expert.pick(epoch, demand)
        self._label(self.rows.steps(epoch, demand), NO_ACTION if tote is None else tote.id)
        return tote


class LabellingHold(_Labelling):
    def hold(self, epoch: Epoch, station: StationState, tote: ToteState) -> bool:
        keep = self.expert.hold(epoch, station, tote)
        self._label(self.rows.steps(epoch, station, tote), HOLD if keep else RETURN)
        return keep


class LabellingRobot(_Labelling):
    """C-SGH's trips labelled stop by stop; with an ``actor`` (DAgger), C-SGH plans on a
    fork of the draft and the actor's trips are the ones carried out, so that the labels are
    C-SGH's answers in the warehouse states the actor leads to."""

    def __init__(self, rows, expert, out: Samples, actor: RobotChooser | None = None):
        super().__init__(rows, expert, out)
        self.actor = actor

    def reset(self, instance: Instance, seed: int) -> None:
        super().reset(instance, seed)
        if self.actor is not None:
            self.actor.reset(instance, seed)

    def assign(self, epoch: Epoch, robots: list[str], tasks: list[ScoredMove]) -> None:
        if self.actor is None:
            self._label_trips(epoch, robots, tasks)
        else:
            self._label_trips(dataclasses.replace(epoch, draft=epoch.draft.fork()), robots, tasks)
            self.actor.assign(epoch, robots, tasks)

    def _label_trips(self, epoch: Epoch, robots: list[str], tasks: list[ScoredMove]) -> None:
        """C-SGH's trips for ``robots`` planned on ``epoch``'s draft, and one label a stop."""
        sub = self.rows.subproblem(epoch, robots, tasks)  # before C-SGH commits its trips
        planned = len(epoch.draft.robot_plans)
        self.expert.assign(epoch, robots, tasks)
        task_of = {t.tote.id: i for i, t in enumerate(tasks)}
        routes = {
            plan.robot: [("P" if s.action == "load" else "D", task_of[s.tote]) for s in plan.stops]
            for plan in epoch.draft.robot_plans[planned:]
        }
        in_time_order(sub, routes, self._record)  # the robots in time order, as the head builds their trips


def labelling_csgh(system: System, out: dict[str, Samples], preset: Preset) -> EpochPipeline:
    """The tuned C-SGH (``preset``) of ``system``, recording its choices of the stages in
    ``out`` (tote, hold, robot: any of them) into ``out``."""
    params = for_system(preset, system)
    labelling = {
        "tote": lambda samples: LabellingTote(ToteRows(), CSGHTote(params), samples),
        "hold": lambda samples: LabellingHold(HoldRows(), CSGHHold(params), samples),
        "robot": lambda samples: LabellingRobot(RobotRows(), CSGHRobot(params), samples),
    }
    return compose("csgh", params=params, choosers={stage: labelling[stage](out[stage]) for stage in out})


def acting_pipeline(acting: str, store: str | Path, system: System) -> EpochPipeline:
    """The policy ``acting`` (a name: ``bq@family``) of ``system``, its heads from ``store``;
    ValueError (a ModelStoreError among them) if it cannot load or has no robot stage to act."""
    policy = make_policy(acting, PolicyOptions(model_store=store), system=system)
    if not isinstance(policy, EpochPipeline):
        raise ValueError(f"{acting!r} is not an epoch pipeline whose robot stage could act (bq, bq@NAME, mappo, ...)")
    return policy


def dagger_pipeline(system: System, out: Samples, preset: Preset, acting: str, store: str | Path) -> EpochPipeline:
    """The learned pipeline ``acting`` of ``system``, its robot trips labelled by the C-SGH
    on ``preset`` into ``out`` (DAgger, :class:`LabellingRobot`)."""
    policy = acting_pipeline(acting, store, system)
    policy.robot = LabellingRobot(
        RobotRows(), CSGHRobot(for_system(preset, system)), out, actor=cast(RobotChooser, policy.robot)
    )
    return policy


def record_episode(job: tuple[System, str, int, str, tuple[str, ...], str | None, str]) -> dict[str, Samples]:
    """One episode of (system, instance set, seed, profile, stages, acting, store) by the C-SGH
    tuned on that profile (``family``: the seed's member), or by the policy ``acting`` with
    that C-SGH labelling its robot stage; its samples of those stages."""
    system, name, seed, profile, stages, acting, store = job
    out = {stage: Samples() for stage in stages}
    instance = generate(name, system, seed, member_for(profile, seed))
    preset = tuned_on(profile)[1]
    if acting is None:
        policy = labelling_csgh(system, out, preset)
    else:
        policy = dagger_pipeline(system, out["robot"], preset, acting, store)
    Simulation(instance, policy, seed=seed).run()
    return out


def merge(parts: list[Samples]) -> Samples:
    total = Samples()
    for part in parts:
        for name in ("cont", "kind", "mask", "target"):
            getattr(total, name).extend(getattr(part, name))
        total.steps, total.forced, total.cut = (
            total.steps + part.steps,
            total.forced + part.forced,
            total.cut + part.cut,
        )
    return total


def save_samples(samples: Samples, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    offsets = np.cumsum([0] + [len(k) for k in samples.kind])

    def flat(parts: list[np.ndarray], dtype) -> np.ndarray:  # an episode may have no sample of a stage
        return np.concatenate(parts) if parts else np.zeros(0, dtype)

    np.savez_compressed(
        path,
        cont=flat(samples.cont, np.float32),
        kind=flat(samples.kind, np.int64),
        mask=flat(samples.mask, bool),
        target=flat(samples.target, bool),
        offsets=offsets,
        counts=np.array([samples.steps, samples.forced, samples.cut, samples.repeated]),
    )


def load_samples(path: str | Path, limit: int | None = None) -> Samples:
    """The samples of one ``.npz`` split (``limit``: the first N only)."""
    with np.load(path) as data:
        offsets = data["offsets"]
        n = len(offsets) - 1 if limit is None else min(limit, len(offsets) - 1)
        out = Samples()
        for name in ("cont", "kind", "mask", "target"):
            flat = data[name]
            getattr(out, name).extend(flat[offsets[i] : offsets[i + 1]] for i in range(n))
        out.steps, out.forced, out.cut, out.repeated = (int(x) for x in data["counts"])
    return out


def generate_online(
    system: System,
    sets: list[str],
    train_seeds: range,
    val_seeds: range,
    out: str | Path,
    *,
    workers: int = 1,
    progress: bool = True,
    command: str = "",
    profile: str = "default",
    stages: tuple[str, ...] = ONLINE_STAGES,
    acting: str | None = None,
    store: str | Path = DEFAULT_STORE,
) -> dict:
    """Record C-SGH's choices of ``stages`` (tote, hold, robot) over ``sets`` x seeds on
    ``profile`` (``family``: one member per seed), by the C-SGH tuned on that profile; write
    both splits. ``acting`` (robot stage only): the policy whose trips are carried out while
    C-SGH labels (DAgger), its heads from ``store``."""
    if acting is not None and stages != ("robot",):
        raise ValueError("an acting policy (DAgger) is for the robot stage alone: C-SGH labels its trips on a fork")
    folder = Path(out) / system
    counts: dict[str, dict] = {stage: {} for stage in stages}
    expert = tuned_on(profile)[0]
    for split, seeds in (("train", train_seeds), ("val", val_seeds)):
        jobs = [(system, name, seed, profile, stages, acting, str(store)) for name in sets for seed in seeds]
        with ProcessPoolExecutor(max(workers, 1)) as pool:
            parts = list(
                tqdm(pool.map(record_episode, jobs), total=len(jobs), desc=f"{system} {split}", disable=not progress)
            )
        for stage in stages:
            samples = merge([p[stage] for p in parts])
            save_samples(samples, folder / stage / f"{split}.npz")
            counts[stage][split] = {
                "samples": len(samples),
                "steps": samples.steps,
                "forced": samples.forced,
                "cut": samples.cut,
            }
    manifest = {
        "format": FORMAT,
        "system": system,
        "expert": "csgh (tuned)" if expert == "csgh" else f"{expert} (tuned on the profile family)",
        "acting": acting,  # the policy that carried out its choices (DAgger); null: the expert itself
        "profile": profile if profile != "family" else "family:SEED (one member per seed)",
        "instance_sets": sets,
        "train_seeds": [train_seeds.start, train_seeds.stop - 1],
        "val_seeds": [val_seeds.start, val_seeds.stop - 1],
        "counts": counts,
        "command": command,
    }
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest
