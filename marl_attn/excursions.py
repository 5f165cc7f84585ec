"""Phase 1's excursions: a wrong motor action held for several steps, so that the learners
see states the advisor never drives into (the road's edge, a robot close ahead) and the
advisor's labels of the way back.

``phases.advisor_noise`` replaces single steps with random actions; one step rarely moves the
robot far from the advisor's path. An excursion (``phases.advisor_excursions``) starts at a
phase-1 motor step with ``probability`` (when none is running): a motor action other than the
advisor's, drawn uniformly, is held for a number of motor steps drawn uniformly from
``min_steps`` .. ``max_steps``, whatever the advisor says meanwhile. Infos say
``chosen_by: excursion`` on those steps (the executed action may equal the advisor's later on:
then ``advisor``); ``advisor_action`` holds the advisor's choice, the lesson. This is noise
injection for imitation learning with a longer correlation time (compare DART, Laskey et al.
2017), a departure from the paper.
"""

from __future__ import annotations

import numpy as np

from marl_attn.fusion import N_MOTOR


class Excursions:
    """The excursion state of one env: ``step(advice, rng)`` gives the action to run instead
    of the advisor's, or None. ``reset()`` at every episode start ends a running one."""

    def __init__(self, probability: float, min_steps: int, max_steps: int):
        if not 0.0 <= probability <= 1.0:
            raise ValueError(f"excursion probability must lie in [0, 1], got {probability}")
        if not 1 <= min_steps <= max_steps:
            raise ValueError(
                f"excursion steps must satisfy 1 <= min_steps <= max_steps, got {min_steps} "
                f"and {max_steps}"
            )
        self.probability = float(probability)
        self.min_steps = int(min_steps)
        self.max_steps = int(max_steps)
        self.reset()

    @classmethod
    def from_settings(cls, settings) -> Excursions:
        """From a scenario's ``phases.advisor_excursions`` section."""
        return cls(settings.probability, settings.min_steps, settings.max_steps)

    def reset(self) -> None:
        self.action: int | None = None
        self.left = 0  # motor steps of the running excursion still to come

    @property
    def running(self) -> bool:
        return self.left > 0

    def step(self, advice: int, rng: np.random.Generator) -> int | None:
        """The held action of this motor step (None: the advisor's or the noise's step).

        Draws from ``rng`` only when ``probability`` > 0, so that a scenario without
        excursions keeps its random stream."""
        if self.left == 0:
            if self.probability <= 0.0 or rng.random() >= self.probability:
                return None
            others = [a for a in range(N_MOTOR) if a != int(advice)]
            self.action = int(others[int(rng.integers(len(others)))])
            self.left = int(rng.integers(self.min_steps, self.max_steps + 1))
        self.left -= 1
        return self.action
