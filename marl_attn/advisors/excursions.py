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

``stop_before`` (None: off) ends a running excursion, before its drawn length, when holding
its action that many more control periods would take the body past the road's edge or into
another robot (the env asks the scripted corrector's kinematic check): the robot comes close
to the edge and the advisor's way back is driven and labelled, where an excursion run to its
end would often leave the road and end the phase-1 episode there.

``near_robot_probability`` (None: ``probability``) is the start probability instead while
another robot lies within ``near_robot_gap`` metres (body to body) to the left, ahead or to the
right: more excursions where the collisions come. On the paper's road phase 1 drives that
near a robot at about a fifth of its motor steps (gap 0.5 m); measured at 0.1, the option is
not the recipe (docs/results.md, "more excursions near the robots").
"""

from __future__ import annotations

import math

import numpy as np

from marl_attn.world.epuck import MOTOR_ACTIONS


class Excursions:
    """The excursion state of one env: ``step(advice, rng)`` gives the action to run instead
    of the advisor's, or None. ``reset()`` at every episode start ends a running one."""

    def __init__(
        self,
        probability: float,
        min_steps: int,
        max_steps: int,
        near_robot_probability: float | None = None,
        near_robot_gap: float = 0.5,
        stop_before: int | None = None,
    ):
        for p in (probability, near_robot_probability):
            if p is not None and not 0.0 <= p <= 1.0:
                raise ValueError(f"excursion probability must lie in [0, 1], got {p}")
        if not near_robot_gap > 0.0:
            raise ValueError(f"near_robot_gap must be positive, got {near_robot_gap}")
        if not 1 <= min_steps <= max_steps:
            raise ValueError(
                f"excursion steps must satisfy 1 <= min_steps <= max_steps, got {min_steps} "
                f"and {max_steps}"
            )
        self.probability = float(probability)
        self.min_steps = int(min_steps)
        self.max_steps = int(max_steps)
        self.near_robot_probability = (
            None if near_robot_probability is None else float(near_robot_probability)
        )
        self.near_robot_gap = float(near_robot_gap)
        if stop_before is not None and stop_before < 1:
            raise ValueError(f"stop_before must be at least 1 control period, got {stop_before}")
        self.stop_before = None if stop_before is None else int(stop_before)
        self.reset()

    @classmethod
    def from_settings(cls, settings) -> Excursions:
        """From a scenario's ``phases.advisor_excursions`` section."""
        return cls(
            settings.probability,
            settings.min_steps,
            settings.max_steps,
            settings.near_robot_probability,
            settings.near_robot_gap,
            settings.stop_before,
        )

    @property
    def active(self) -> bool:
        """Whether any excursion can start (a probability above 0)."""
        return self.probability > 0 or bool(self.near_robot_probability)

    def start_probability(self, gap: float = math.inf, side: str = "none") -> float:
        """The chance that an excursion starts at a step with the nearest robot ``gap``
        metres away on ``side`` (``left``, ``ahead``, ``right``, ``behind``, ``none``)."""
        near = gap < self.near_robot_gap and side in ("left", "ahead", "right")
        if near and self.near_robot_probability is not None:
            return self.near_robot_probability
        return self.probability

    def reset(self) -> None:
        self.action: int | None = None
        self.left = 0  # motor steps of the running excursion still to come

    @property
    def running(self) -> bool:
        return self.left > 0

    def step(
        self,
        advice: int,
        rng: np.random.Generator,
        gap: float = math.inf,
        side: str = "none",
        danger=None,
    ) -> int | None:
        """The held action of this motor step (None: the advisor's or the noise's step);
        ``gap`` and ``side`` say where the nearest robot is (see ``start_probability``);
        ``danger(action, periods)`` says whether holding ``action`` that many control periods
        fails (asked only with ``stop_before``).

        Draws from ``rng`` only when the start probability is above 0, so that a scenario
        without excursions keeps its random stream."""
        if self.left == 0:
            p = self.start_probability(gap, side)
            if p <= 0.0 or rng.random() >= p:
                return None
            others = [a for a in range(len(MOTOR_ACTIONS)) if a != int(advice)]
            self.action = int(others[int(rng.integers(len(others)))])
            self.left = int(rng.integers(self.min_steps, self.max_steps + 1))
        if self.stop_before is not None and danger is not None:
            if danger(self.action, self.stop_before):
                self.left = 0  # the advisor takes over before the failure
                return None
        self.left -= 1
        return self.action
