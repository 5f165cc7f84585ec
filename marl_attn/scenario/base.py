"""The base of the scenario models: strict, frozen pydantic models, the error they raise,
and a scenario's content hash."""

from __future__ import annotations

import hashlib
import json

from pydantic import BaseModel, ConfigDict


class ScenarioError(ValueError):
    """A scenario that cannot be used; ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))

    def __reduce__(self):  # pickles whole (Ray sends errors between processes)
        return (type(self), (self.problems,))


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def scenario_hash(scenario) -> str:
    """SHA-256 of a scenario's full ``model_dump`` as canonical JSON (hex): two scenarios
    with equal fields have equal hashes, whatever file or overrides made them."""
    text = json.dumps(scenario.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def differences(a, b, where: str = "", limit: int = 6) -> list[str]:
    """Dotted paths where two model dumps differ (at most ``limit``)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += differences(a.get(k), b.get(k), f"{where}.{k}" if where else k, limit)
            if len(out) >= limit:
                return out[:limit]
        return out
    return [] if a == b else [where or "(the whole scenario)"]
