"""Agent files say whose they are and are read checked: a file of another agent, kind or
input size, of another format version, cut short, missing an array or holding NaN is one
RunFileError line naming the file (the faults written into real files)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from marl_attn.agents.acl import ACLAgent
from marl_attn.agents.lde import LDEAgent
from marl_attn.agents.learner import BayesianPartitionLearner
from marl_attn.npz_files import RunFileError


def _taught(agent: str, dim: int, seed: int = 0) -> LDEAgent:
    """An LDE that has learned a few demonstrations (its file holds a mixture)."""
    lde = LDEAgent.for_agent(agent, dim, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(20):
        x = rng.random(dim)
        lde.learner.imitate(x, int(rng.integers(5)))
    return lde


def _entries(path: Path) -> tuple[dict, dict]:
    with np.load(path) as z:
        entries = {k: z[k] for k in z.files}
    return entries, json.loads(bytes(entries.pop("meta")).decode())


def _rewrite(path: Path, entries: dict, meta: dict) -> None:
    meta_bytes = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    with open(path, "wb") as f:
        np.savez(f, **entries, meta=meta_bytes)


def test_an_lde_file_records_its_agent_kind_input_size_and_version(tmp_path):
    path = _taught("lde_mn", 4).save(tmp_path / "lde_mn.npz")
    _, meta = _entries(path)
    assert {k: meta[k] for k in ("format", "version", "agent", "kind", "input_size")} == {
        "format": "marl_attn.learner", "version": 2, "agent": "lde_mn", "kind": "vision",
        "input_size": 4,
    }  # fmt: skip
    ir = _entries(_taught("lde_ir", 8).save(tmp_path / "lde_ir.npz"))[1]
    assert (ir["agent"], ir["kind"], ir["input_size"]) == ("lde_ir", "ir", 8)
    acl = _entries(ACLAgent().save(tmp_path / "acl.npz"))[1]
    assert (acl["agent"], acl["kind"], acl["input_size"], acl["version"]) == ("acl", "acl", 35, 2)


def test_a_file_loads_into_its_own_agent_as_it_was_saved(tmp_path):
    lde = _taught("lde_ln", 4, seed=3)
    path = lde.save(tmp_path / "lde_ln.npz")
    again = LDEAgent.for_agent("lde_ln", 4, seed=99).load(path)
    x = np.full(4, 0.3)
    np.testing.assert_array_equal(again.act(x)["belief"], lde.act(x)["belief"])
    assert again.learner.rng.random() == lde.learner.rng.random()


def test_a_file_of_another_lde_of_the_same_size_is_refused(tmp_path):
    """lde_mn and lde_ln both read 4 fractions: only the agent id tells their files apart."""
    path = _taught("lde_ln", 4).save(tmp_path / "lde_mn.npz")  # swapped
    with pytest.raises(RunFileError) as err:
        LDEAgent.for_agent("lde_mn", 4).load(path)
    assert str(err.value) == (
        f"{path}: the file of lde_ln (kind vision, input size 4), not of lde_mn (kind vision, "
        "input size 4) (agent differs); put each agent's own file back"
    )


def test_a_file_of_another_kind_or_input_size_is_refused(tmp_path):
    path = _taught("full_observer", 32).save(tmp_path / "x.npz")
    with pytest.raises(RunFileError, match=r"\(agent and kind and input_size differ\)"):
        LDEAgent.for_agent("lde_ir", 8).load(path)
    with pytest.raises(RunFileError, match=r"not of no agent \(kind learner, input size 8\) "
                       r"\(agent and kind and input_size differ\)"):  # fmt: skip
        BayesianPartitionLearner.load(path, expect={"agent": None, "kind": "learner",
                                                    "input_size": 8})  # fmt: skip
    with pytest.raises(RunFileError, match=r"x.npz: not an ACL file \(format 'marl_attn.learner', "
                       r"not 'marl_attn.acl'\)"):  # fmt: skip
        ACLAgent.load(path)
    acl = ACLAgent().save(tmp_path / "acl.npz")
    with pytest.raises(RunFileError, match=r"acl.npz: not a learner file \(format 'marl_attn.acl'"):
        LDEAgent.for_agent("lde_mn", 4).load(acl)


def test_a_file_of_the_first_format_says_so(tmp_path):
    path = _taught("lde_mn", 4).save(tmp_path / "lde_mn.npz")
    entries, meta = _entries(path)
    for k in ("version", "agent", "kind", "input_size"):
        del meta[k]
    _rewrite(path, entries, {**meta, "format": "marl_attn.learner/1"})
    with pytest.raises(RunFileError) as err:
        LDEAgent.for_agent("lde_mn", 4).load(path)
    assert str(err.value) == (
        f"{path}: a learner file of format version 1, this marl_attn reads version 2; train the "
        "run again"
    )


@pytest.mark.parametrize("keep", [0, 10, 0.5, -20])
def test_a_file_cut_short_is_one_line(tmp_path, keep):
    for name, save, load in (
        ("lde_mn", lambda p: _taught("lde_mn", 4).save(p),
         lambda p: LDEAgent.for_agent("lde_mn", 4).load(p)),
        ("acl", lambda p: ACLAgent().save(p), ACLAgent.load),
    ):  # fmt: skip
        path = save(tmp_path / f"{name}.npz")
        data = path.read_bytes()
        n = int(len(data) * keep) if isinstance(keep, float) else keep % len(data)
        path.write_bytes(data[:n])
        what = "ACL" if name == "acl" else "learner"
        with pytest.raises(RunFileError) as err:
            load(path)
        assert str(err.value).startswith(f"{path}: not a readable {what} file (truncated or not "
                                         "an .npz archive: ")  # fmt: skip
        assert "\n" not in str(err.value)


def test_non_finite_arrays_and_numbers_are_refused(tmp_path):
    path = _taught("lde_rn", 4).save(tmp_path / "lde_rn.npz")
    entries, meta = _entries(path)
    for key, bad in (("W", np.nan), ("mix_mu", np.inf), ("critic_P", -np.inf)):
        broken = {k: v.copy() for k, v in entries.items()}
        broken[key].flat[0] = bad
        _rewrite(path, broken, meta)
        with pytest.raises(RunFileError) as err:
            LDEAgent.for_agent("lde_rn", 4).load(path)
        assert str(err.value) == (
            f"{path}: array {key!r} holds NaN or infinite values; the file is damaged"
        )
    _rewrite(path, entries, {**meta, "tau": float("nan")})
    with pytest.raises(RunFileError, match=r"meta 'tau' is nan, not a finite number"):
        LDEAgent.for_agent("lde_rn", 4).load(path)
    acl = ACLAgent()
    acl._context(1)  # the option values of one attended set
    acl_path = acl.save(tmp_path / "acl.npz")
    entries, meta = _entries(acl_path)
    key = next(k for k in entries if k.endswith("_P"))
    entries[key].flat[0] = np.nan
    _rewrite(acl_path, entries, meta)
    with pytest.raises(RunFileError, match=rf"array '{key}' holds NaN or infinite values"):
        ACLAgent.load(acl_path)


def test_a_file_missing_an_array_or_with_a_wrong_shape_is_one_line(tmp_path):
    path = _taught("lde_lf", 4).save(tmp_path / "lde_lf.npz")
    entries, meta = _entries(path)
    _rewrite(path, {k: v for k, v in entries.items() if k != "rsum"}, meta)
    with pytest.raises(RunFileError, match=r"lde_lf.npz: damaged learner file \(KeyError: 'rs"):
        LDEAgent.for_agent("lde_lf", 4).load(path)
    _rewrite(path, {**entries, "W": entries["W"][:3]}, meta)
    with pytest.raises(RunFileError, match=r"lde_lf.npz: damaged learner file \(ValueError: "):
        LDEAgent.for_agent("lde_lf", 4).load(path)
    _rewrite(path, entries, {**meta, "rng": {"bit_generator": "nope"}})
    with pytest.raises(RunFileError, match=r"lde_lf.npz: damaged learner file \("):
        LDEAgent.for_agent("lde_lf", 4).load(path)


def test_a_file_whose_header_is_not_json_is_one_line(tmp_path):
    path = tmp_path / "lde_mf.npz"
    with open(path, "wb") as f:
        np.savez(f, meta=np.frombuffer(b"{not json", np.uint8), W=np.zeros(3))
    with pytest.raises(RunFileError, match=r"lde_mf.npz: not a learner file \(no readable 'meta'"):
        LDEAgent.for_agent("lde_mf", 4).load(path)
    with open(path, "wb") as f:
        np.savez(f, W=np.zeros(3))
    with pytest.raises(RunFileError, match=r"lde_mf.npz: not a learner file \(no readable 'meta'"):
        LDEAgent.for_agent("lde_mf", 4).load(path)
    with pytest.raises(RunFileError, match=r"nowhere.npz: no such learner file"):
        LDEAgent.for_agent("lde_mf", 4).load(tmp_path / "nowhere.npz")
