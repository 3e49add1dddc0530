"""Which teacher a shipped head had, read from its manifest (the one record of how it was made).

A head learns from one of three teachers:

* exact stage solutions (``targets: static``, ``olsf expert`` then ``olsf train imitate``):
  CP-SAT's schedules of static stage instances, of which some share is proven optimal and the
  rest is the solver's best within its time limit;
* a heuristic's own choices online (``targets: online``, ``olsf expert --online``): what
  C-SGH chose, epoch by epoch, in whole shifts (its own, or a learned policy's: DAgger);
* coordination training (``trainer: mappo | ippo``): PPO on tote moves, warm-started from an
  imitation head.

A site's channel (``olsf train site``) adapts a head to exact solutions of its own site.
"""

from __future__ import annotations

from typing import Any


def teacher(manifest: dict[str, Any]) -> str:
    """One line: what the head was trained to imitate or to improve."""
    trainer = manifest.get("trainer")
    if trainer is not None:
        warm = _ratio(manifest.get("val_ratio_to_csgh_warm_start"))
        return (
            f"{trainer} on tote moves, {manifest.get('iterations')} iterations from version "
            f"{manifest.get('warm_start')} (which made {warm} of {_reference(manifest)} moves)"
        )
    data = manifest.get("training_data") or {}
    config = manifest.get("config") or {}
    if manifest.get("targets") == "online":
        acting = data.get("acting")
        shifts = "whole shifts" if acting is None else f"the shifts {acting} carried out (DAgger)"
        return f"the choices of {data.get('expert', 'a heuristic')} in {shifts}, {_sets(data)}"
    site = manifest.get("site")
    if site is not None:
        expert = site.get("expert", {})
        return (
            f"exact {manifest['stage']}-stage solves of site {site.get('name')!r} "
            f"({expert.get('records', {}).get('train', '?')} instances, {expert.get('time_limit_s', '?')} s each"
            f"{', proven optima only' if config.get('proven_only') else ''}), from channel {config.get('init_channel')}"
        )
    proven, total = _proven(data, manifest["stage"])
    share = f"{100 * proven / total:.0f}% of {total} proven optimal" if total else "proven share not recorded"
    return (
        f"exact {manifest['stage']}-stage solves ({data.get('solver', 'CP-SAT')}, {data.get('time_limit_s', '?')} s "
        f"each; {share}{', proven optima only' if config.get('proven_only') else ''}), {_sets(data)}"
        + (f", profile {data['profile']}" if "profile" in data else "")
    )


def validation(manifest: dict[str, Any]) -> str:
    """The head's own validation figure: accuracy on held-out expert steps, or its ratio to C-SGH."""
    if "val_ratio_to_csgh" in manifest:
        return f"{_ratio(manifest['val_ratio_to_csgh'])} of {_reference(manifest)} moves"
    accuracy = (manifest.get("metrics") or {}).get("val", {}).get("accuracy")
    return f"accuracy {accuracy:.3f}" if isinstance(accuracy, int | float) else "-"


def _reference(manifest: dict[str, Any]) -> str:
    """Whose moves a coordination run was scored against: the C-SGH of its profile (``reference``)."""
    reference = manifest.get("reference", "csgh")
    return "C-SGH's" if reference == "csgh" else f"{reference}'s"


def _ratio(value: Any) -> str:
    return f"{value:.4f}" if isinstance(value, int | float) else "?"


def _proven(data: dict[str, Any], stage: str) -> tuple[int, int]:
    status = data.get("counts", {}).get(stage, {}).get("train", {}).get("status", {})
    return status.get("OPTIMAL", 0), sum(status.values())


def _sets(data: dict[str, Any]) -> str:
    sets = data.get("instance_sets") or []
    seeds = data.get("train_seeds") or []
    where = f"{sets[0]}..{sets[-1]}" if sets else "?"
    return where + (f", seeds {seeds[0]}-{seeds[-1]}" if len(seeds) == 2 else "")
