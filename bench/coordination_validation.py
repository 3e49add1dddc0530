"""Each model-store channel's heads (``current``: the imitation-learned warm start; ``mappo``,
``ippo``: the coordination trainers') scored as the trainer scores them: greedy episodes on
the trainer's default validation instances, summed tote moves over C-SGH's on the same.

    python bench/coordination_validation.py [--systems hai,exotec] [--store model_store]
"""

from __future__ import annotations

import argparse
import sys

from olsf.policies.learned import model_store
from olsf.simulator import instances
from olsf.simulator.seeds import VALIDATION
from olsf.stages.spec import STAGE_NAMES as STAGES
from olsf.training.imitation.export import head_from_onnx
from olsf.training.mappo.train import CoordinationConfig, Pool, validate, validation_reference


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--systems", default="hai,exotec")
    parser.add_argument("--store", default=str(model_store.DEFAULT_STORE))
    args = parser.parse_args()
    print("| system | channel | validation tote moves / C-SGH |\n|---|---|---|")
    for system in args.systems.split(","):
        cfg = CoordinationConfig("mappo", system, workers=1, store=args.store)
        names = instances.expand_names(cfg.val_sets)
        reference = validation_reference(system, names, VALIDATION.take(cfg.val_seeds))
        sizes = [instances.SIZES[n] for n in names]
        for channel in model_store.CHANNELS:
            try:
                loaded = [model_store.load(args.store, system, s, channel=channel) for s in STAGES]
            except model_store.ModelStoreError:
                print(f"| {system} | {channel} | - (no models) |")
                continue
            actors = {s: head_from_onnx(data, manifest["model"]) for s, (data, manifest) in zip(STAGES, loaded)}
            ratio = validate(
                Pool(1, None), actors, cfg, reference, max(z.stations for z in sizes), max(z.robots for z in sizes)
            )
            print(f"| {system} | {channel} | {ratio:.4f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
