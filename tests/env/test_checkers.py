"""Every PettingZoo checker over every phase, with the env's defaults (PettingZoo's own
``test/all_parameter_combs_test.py`` pattern): ``api_test``, ``parallel_api_test``,
``seed_test``, ``parallel_seed_test``, ``state_test`` and ``render_test`` (its human mode
in a process of its own under Xvfb). The checkers sample every action space without the
ACL's mask and with expertness anywhere in its Box: the default invalid-action policy
keeps them running.

Beside them, the parallel API test over every bundled scenario with episodes that last its
500 cycles (no laps, no termination on collision or off the road, 600 motor steps).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from gui_helpers import start_xvfb, stop
from pettingzoo.test import (
    api_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)
from pinned import START_KW

import marl_attn
from marl_attn.env import env as aec_env
from marl_attn.env.render import HEIGHT, WIDTH

PHASES = [1, 2, 3]
REPO = Path(__file__).resolve().parents[2]
BAD_WARNINGS = ("Live agent was not given", "was dead last turn", "State ")
LONG = dict(
    episode__laps=0,
    episode__terminate_on_collision=False,
    episode__max_off_road_steps=100000,
    episode__max_motor_steps=600,
    **START_KW,
)


def bad_warnings(caught) -> dict[str, int]:
    """The checkers' warnings of agents missing from (or extra in) a step's dicts, or of a
    state that is not a proper array, counted."""
    msgs = [str(w.message) for w in caught if any(b in str(w.message) for b in BAD_WARNINGS)]
    return {m: msgs.count(m) for m in sorted(set(msgs))}


def run_checker(fn, *args, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn(*args, **kw)
    return bad_warnings(caught)


@pytest.mark.parametrize("phase", PHASES)
def test_api_test(phase):
    env = aec_env("paper", phase=phase)
    assert run_checker(api_test, env, num_cycles=300) == {}
    assert env.unwrapped.phase == phase, f"phase {env.unwrapped.phase}, expected {phase}"
    env.close()


@pytest.mark.parametrize("phase", PHASES)
def test_parallel_api_test(phase):
    env = marl_attn.parallel_env("paper", phase=phase)
    assert run_checker(parallel_api_test, env, num_cycles=300) == {}
    env.close()


@pytest.mark.parametrize("phase", PHASES)
def test_seed_test(phase):
    assert run_checker(seed_test, lambda: aec_env("paper", phase=phase), 100) == {}


@pytest.mark.parametrize("phase", PHASES)
def test_parallel_seed_test(phase):
    built = []

    def make():
        built.append(marl_attn.parallel_env("paper", phase=phase))
        return built[-1]

    assert run_checker(parallel_seed_test, make, 100) == {}
    steps = [env.last_info.get("truth", {}).get("steps", 0) for env in built]
    # the checker ran both envs past their first steps (a masked or out-of-Box sample in
    # phase 3 or the full expertness Box does not stop it)
    assert steps[0] == steps[1] and steps[0] > 1, f"world steps of the two envs: {steps}"


@pytest.mark.parametrize("phase", PHASES)
def test_state_test(phase):
    aec = aec_env("paper", phase=phase)
    par = marl_attn.parallel_env("paper", phase=phase)
    assert run_checker(state_test, aec, par, num_cycles=50) == {}
    want = 74 if phase == 3 else 32
    assert aec.unwrapped.state_space.shape == (want,), f"{aec.unwrapped.state_space}"
    assert par.state().shape == (want,) and par.state().dtype == np.float32
    aec.close()
    par.close()


@pytest.mark.parametrize("phase", PHASES)
def test_render_test_rgb_array(phase):
    built = []

    def env_fn(render_mode=None):
        env = aec_env("paper", phase=phase, render_mode=render_mode)
        if render_mode == "human":
            # this process has no display: the human mode runs under Xvfb below
            env.metadata = {**env.metadata, "render_modes": ["rgb_array"]}
        built.append((render_mode, env))
        return env

    shapes = []

    def frame_ok(res):
        shapes.append(res.shape)
        return res.shape == (HEIGHT, WIDTH, 3) and res.dtype == np.uint8

    render_test(env_fn, custom_tests={"rgb_array": frame_ok})
    modes = [m for m, _ in built]
    assert modes == ["human", "rgb_array"], f"render_test built envs for {modes}"
    assert built[0][1].unwrapped._world is None, "reading the metadata opened a world"
    assert shapes == [(HEIGHT, WIDTH, 3)] * 5, f"rgb_array frames {shapes}"


RENDER_ALL = textwrap.dedent(
    """
    import marl_attn.env
    from pettingzoo.test import render_test
    for phase in (1, 2, 3):
        modes = []
        def env_fn(render_mode=None):
            modes.append(render_mode)
            return marl_attn.env.env("paper", phase=phase, render_mode=render_mode)
        render_test(env_fn)
        print("RESULT", phase, ",".join(str(m) for m in modes), flush=True)
    """
)


def test_render_test_every_mode_under_xvfb():
    if shutil.which("Xvfb") is None:
        if os.environ.get("CI"):
            pytest.fail("install Debian's xvfb (apt-get install -y xvfb)")
        pytest.skip("render_test's human mode needs Xvfb: install Debian's xvfb")
    server, display = start_xvfb(time.time() + 10.0)
    try:
        env = {**os.environ, "DISPLAY": display}
        env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
        run = subprocess.run([sys.executable, "-c", RENDER_ALL], env=env, cwd=REPO,
                             capture_output=True, text=True, timeout=240)  # fmt: skip
    finally:
        stop(server)
    lines = [x.split()[1:] for x in run.stdout.splitlines() if x.startswith("RESULT")]
    assert run.returncode == 0, f"render_test exited {run.returncode}:\n{run.stderr[-3000:]}"
    want = [[str(p), "human,human,rgb_array"] for p in PHASES]
    assert lines == want, f"render_test runs {lines}, expected {want}"


@pytest.mark.parametrize("scenario", ["paper", "winding", "crowded"])
@pytest.mark.parametrize("phase", PHASES)
def test_parallel_api_long_episodes(phase, scenario):
    env = marl_attn.parallel_env(scenario, phase=phase, **LONG)
    assert run_checker(parallel_api_test, env, num_cycles=500) == {}
    assert len(env.agents) == 8, (
        f"phase {phase} {scenario}: {len(env.agents)} live agents after 500 cycles, expected "
        "8 (the episode must last the 500 cycles)"
    )
    steps = env.world.truth.steps
    if phase < 3:
        assert steps == 500, f"phase {phase}: {steps} motor steps in 500 cycles, expected 500"
    else:
        assert 0 < steps < 500, f"phase 3: {steps} motor steps in 500 decision steps"
    env.close()
