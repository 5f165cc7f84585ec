"""The agent protocol: what the training runner calls on any policy, ours or a user's.

The runner calls, for every live agent each env step, ``act(observation, info)`` (``info`` is
the agent's info of the previous step, None after a reset) and passes the result to the env
as that agent's action; after the step it calls ``learn(observation, action, reward,
next_observation, terminated, truncated, info)``. ``save(path)`` / ``load(path)`` persist the
policy (atomically: a temporary file, then a rename). A policy that learns nothing may make
``learn`` a no-op.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Agent(Protocol):
    def act(self, observation: Any, info: dict | None = None) -> Any: ...

    def learn(
        self,
        observation: Any,
        action: Any,
        reward: float,
        next_observation: Any,
        terminated: bool,
        truncated: bool,
        info: dict,
    ) -> None: ...

    def save(self, path) -> Any: ...

    def load(self, path) -> Any: ...
