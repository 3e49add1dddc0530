"""The instance seed ranges, once: which seeds evaluate, which train, which validate.

An instance is ``instances.generate(set, system, seed)``, so a seed range is a set of
instances. The ranges are disjoint, so that no figure is measured on an instance anything
was trained, tuned or selected on (``tests/test_seeds.py``):

========================  ================  =============================================
range                      seeds             who draws from it
========================  ================  =============================================
``EVALUATION``             0 - 9,999         benchmarks and results tables (``olsf bench``:
                                             seeds 0-4), golden traces, examples
``TRAINING``               10,000 - 19,999   imitation data (``olsf expert``: exact stage
                                             solutions on S sets, C-SGH's choices online),
                                             site training, and C-SGH's tuning
                                             (``TUNING``, the same range: the tuning is
                                             C-SGH's training)
``VALIDATION``             20,000 - 29,999   model selection: imitation and coordination
                                             validation splits
``COORDINATION``           30,000 onwards    the episodes of ``olsf train mappo|ippo``
========================  ================  =============================================

The numbers are those every committed model, data set and results table was made with;
changing one changes what those reproduce.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SeedRange:
    """Seeds ``start`` up to ``stop`` (excluded) for one purpose."""

    name: str
    start: int
    stop: int

    def take(self, n: int, offset: int = 0) -> range:
        """``n`` seeds from ``start + offset``; ValueError if they run past the range."""
        first = self.start + offset
        if n < 0 or offset < 0 or first + n > self.stop:
            raise ValueError(f"{n} {self.name} seeds from {first} leave the range {self.start}-{self.stop - 1}")
        return range(first, first + n)

    def __contains__(self, seed: object) -> bool:
        return isinstance(seed, int) and self.start <= seed < self.stop


EVALUATION = SeedRange("evaluation", 0, 10_000)
TRAINING = SeedRange("training", 10_000, 20_000)
#: C-SGH's parameter search and its check draw training seeds (module docstring)
TUNING = TRAINING
VALIDATION = SeedRange("validation", 20_000, 30_000)
COORDINATION = SeedRange("coordination training", 30_000, 2**31)

#: the ranges no two of which share a seed
DISJOINT: tuple[SeedRange, ...] = (EVALUATION, TRAINING, VALIDATION, COORDINATION)
