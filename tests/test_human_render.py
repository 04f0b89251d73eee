"""Gymnasium's ``check_env`` with every render mode, ``"human"`` windows included, on a display.

The other tests render headless (``SDL_VIDEODRIVER=dummy``, ``MUJOCO_GL=egl``), where MuJoCo's
``"human"`` viewer (GLFW) cannot open. Here each registered env runs in a fresh interpreter under
a virtual X display (``xvfb-run``; ``.ci/run`` installs Debian's ``xvfb``), with real windows:
pygame's SDL video driver and MuJoCo's default GLFW backend.
"""

import os
import shutil
import subprocess
import sys

import pytest
from env_helpers import ENV_IDS, EXPECTED_WARNINGS, ROOT

XVFB_RUN = shutil.which("xvfb-run")

CHECK = """
import re, sys, warnings
import gymnasium as gym
import gym_hp_envs
from gymnasium.utils.env_checker import check_env

env_id, expected = sys.argv[1], sys.argv[2:]
env = gym.make(env_id).unwrapped
assert "human" in env.metadata["render_modes"], env.metadata["render_modes"]
with warnings.catch_warnings(record=True) as records:
    warnings.simplefilter("always")
    check_env(env)  # opens every mode of metadata["render_modes"], "human" included
    human = gym.make(env_id, render_mode="human")
    human.reset(seed=0)
    for _ in range(3):
        human.step(human.action_space.sample())
    human.close()
unexpected = [str(w.message) for w in records
              if not any(re.search(p, str(w.message)) for p in expected)]
assert not unexpected, unexpected
print("OK", env_id, env.metadata["render_modes"])
"""


@pytest.mark.skipif(
    XVFB_RUN is None,
    reason="xvfb-run not found: install Debian's xvfb (apt-get install xvfb xauth; .ci/run "
    "does) to check the 'human' render mode on a virtual display",
)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_with_every_render_mode_on_a_display(env_id):
    environ = {k: v for k, v in os.environ.items() if k not in ("SDL_VIDEODRIVER", "MUJOCO_GL")}
    environ["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p
    )
    command = [
        XVFB_RUN,
        "-a",
        "-s",
        "-screen 0 1280x1024x24",
        sys.executable,
        "-c",
        CHECK,
        env_id,
        *EXPECTED_WARNINGS,
    ]
    result = subprocess.run(
        command, capture_output=True, text=True, timeout=180, env=environ, check=False
    )
    if result.returncode != 0:
        # one retry: `xvfb-run -a` can race a virtual display that another test's run is
        # still shutting down (seen once in a full run, never alone); a real failure repeats
        first = result.stdout + result.stderr
        result = subprocess.run(
            command, capture_output=True, text=True, timeout=180, env=environ, check=False
        )
        assert result.returncode == 0, first + "\n--- retry ---\n" + result.stdout + result.stderr
    assert f"OK {env_id}" in result.stdout
