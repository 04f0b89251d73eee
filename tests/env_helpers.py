"""Helpers shared by the environment tests: the env ids, their kwargs variants, rollouts."""

import contextlib
import functools
import os
import re
import shutil
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.mujoco import MujocoEnv
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common import env_checker as sb3_checker

import gym_hp_envs
from gym_hp_envs.core.headless import has_display

ROOT = Path(gym_hp_envs.__file__).resolve().parents[1]


def registered_env_ids():
    """The ids of the envs that ``gym_hp_envs`` registers, from ``gymnasium.registry``.

    Every spec whose entry point and native vector entry point are in ``gym_hp_envs`` (a
    test's own registration of one of our classes, without a native vector env, is left out).
    """
    return sorted(
        spec.id
        for spec in gym.registry.values()
        if isinstance(spec.entry_point, str)
        and spec.entry_point.startswith("gym_hp_envs.")
        and isinstance(spec.vector_entry_point, str)
        and spec.vector_entry_point.startswith("gym_hp_envs.")
    )


ENV_IDS = registered_env_ids()

#: Env-specific constructor kwargs, each tested like the defaults (an env not listed: none).
EXTRA_KWARGS = {
    "HP-MountainCar-v0": [{"start_distribution": "classic"}],
    "HP-PuckPush-v0": [{"hidden": ("puck_mass",)}],
    "HP-PuckTow-v0": [{"hidden": ("puck_mass",)}],  # tethered by default
    "HP-UAV-v0": [
        {"hidden": "ambient_temperature"},
        {"hidden": ("payload_mass", "ambient_temperature")},
    ],
    "HP-UAVHover-v0": [
        {"hidden": "ambient_temperature"},
        {"hidden": ("payload_mass", "ambient_temperature")},
    ],
}

#: Warnings that ``check_env`` may give: Gymnasium's advice against infinite Box bounds
#: (velocities have none, as in Gymnasium's MuJoCo envs, whose own tests ignore it too).
EXPECTED_WARNINGS = (r"A Box observation space (minimum|maximum) value is -?infinity",)


def default_prior(env_id, **kwargs):
    """The hidden-parameter prior of ``env_id`` made with ``kwargs``."""
    env = gym.make(env_id, **kwargs)
    prior = env.unwrapped.hidden_param_prior
    env.close()
    return prior


def prior_kwargs(env_id, **kwargs):
    """``kwargs`` variants that set the prior: the default, a discrete set and a range."""
    prior = default_prior(env_id, **kwargs)
    name = prior.names[0]
    low, high = prior.bounds(name)
    return [
        dict(kwargs),
        {**kwargs, "hidden_param_values": {name: [low, high]}},
        {**kwargs, "hidden_param_range": {name: (low, high)}},
    ]


def kwargs_variants(env_id):
    """Every kwargs variant of ``env_id``: the prior variants and the env-specific ones."""
    return prior_kwargs(env_id) + EXTRA_KWARGS.get(env_id, [])


def variant_cases():
    """``(env_id, kwargs)`` pairs of every env and variant, for ``pytest.mark.parametrize``."""
    return [(env_id, kwargs) for env_id in ENV_IDS for kwargs in kwargs_variants(env_id)]


def assert_make_raises(env_id, match, **kwargs):
    """``gym.make`` and ``gym.make_vec`` (the native vector env) both raise a ``ValueError``
    matching ``match`` with ``kwargs``."""
    with pytest.raises(ValueError, match=match):
        gym.make(env_id, **kwargs)
    with pytest.raises(ValueError, match=match):
        gym.make_vec(env_id, num_envs=2, **kwargs)


def fixed_value(prior, name):
    """A value for a reset override, inside the bounds of ``prior`` but in no discrete set."""
    low, high = prior.bounds(name)
    return low + 0.37 * (high - low) if high > low else low + 0.5


def actions(space, n, seed):
    """``n`` random actions of ``space`` (a single or a batched space), seeded."""
    space.seed(seed)
    return [space.sample() for _ in range(n)]


def rollout(env, seed, actions, options=None):
    """Reset with ``seed`` and step ``actions``; return the stacked observations and infos."""
    obs, info = env.reset(seed=seed, options=options)
    observations, infos = [obs], [info]
    for action in actions:
        obs, _, terminated, truncated, info = env.step(action)
        observations.append(obs)
        infos.append(info)
        if np.ndim(terminated) == 0 and (terminated or truncated):
            obs, info = env.reset()
            observations.append(obs)
            infos.append(info)
    return np.stack(observations), infos


def run_python(code, env=None):
    """Run ``code`` in a fresh interpreter, warnings as errors; return the completed process."""
    pythonpath = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    return subprocess.run(
        [sys.executable, "-W", "error", "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": pythonpath, **(env or {})},
    )


def needs_window(env):
    """Whether ``render_mode="human"`` of ``env`` opens a real window (MuJoCo's GLFW viewer);
    pygame's windows open headless with ``SDL_VIDEODRIVER=dummy`` (set by ``conftest.py``)."""
    return isinstance(env.unwrapped, MujocoEnv)


def uses_mujoco(env_id):
    return gym.spec(env_id).entry_point.startswith("gym_hp_envs.pusher")


@functools.cache
def mujoco_render_error():
    """Why MuJoCo cannot render offscreen here (``None`` if it can), probed in a subprocess."""
    code = (
        "import mujoco\n"
        'model = mujoco.MjModel.from_xml_string(\'<mujoco><worldbody><geom size=".1"/>'
        "</worldbody></mujoco>')\n"
        "with mujoco.Renderer(model, 8, 8) as renderer:\n"
        "    renderer.update_scene(mujoco.MjData(model))\n"
        "    renderer.render()\n"
    )
    result = run_python(code)
    if result.returncode == 0:
        return None
    last = (result.stderr.strip().splitlines() or ["(no message)"])[-1]
    return f"MuJoCo cannot render offscreen with MUJOCO_GL={os.environ.get('MUJOCO_GL')}: {last}"


def render_modes_here(env):
    """The render modes of ``env`` that can be tested on this machine.

    ``"human"`` of an env that opens a real window needs a display; every other mode renders
    offscreen (pygame surfaces, or MuJoCo with the ``MUJOCO_GL`` backend).
    """
    modes = list(env.metadata["render_modes"])
    if needs_window(env) and not has_display():
        modes.remove("human")
    return modes


def check_warnings(records, expected=EXPECTED_WARNINGS):
    """Fail on any recorded warning that matches none of ``expected`` (regular expressions)."""
    unexpected = [
        f"{w.category.__name__}: {w.message}"
        for w in records
        if not any(re.search(pattern, str(w.message)) for pattern in expected)
    ]
    assert not unexpected, unexpected


@contextlib.contextmanager
def recording_warnings():
    """Record every warning given inside (repeats included), as a list."""
    with warnings.catch_warnings(record=True) as records:
        warnings.simplefilter("always")
        yield records


def gym_check_env(env_id, render_modes=None, **kwargs):
    """Gymnasium's ``check_env`` on ``gym.make(env_id, **kwargs).unwrapped``, render check on.

    The render check opens every mode in ``render_modes`` (default: :func:`render_modes_here`);
    a warning not in ``EXPECTED_WARNINGS`` fails.
    """
    if uses_mujoco(env_id) and mujoco_render_error():
        pytest.skip(mujoco_render_error())
    env = gym.make(env_id, **kwargs).unwrapped
    modes = render_modes_here(env) if render_modes is None else list(render_modes)
    if modes != list(env.metadata["render_modes"]):
        env.metadata = {**env.metadata, "render_modes": modes}  # this instance only
    with recording_warnings() as records:
        check_env(env)
    env.close()
    check_warnings(records)


def sb3_check_env(env_id, **kwargs):
    """SB3's ``check_env`` on ``gym.make(env_id, **kwargs)``; any warning fails."""
    with recording_warnings() as records:
        sb3_checker.check_env(gym.make(env_id, **kwargs))
    check_warnings(records, expected=())


def load_script(path):
    """The module of the script at ``path`` (relative to the repository root, e.g.
    ``"scripts/env_checks/uav_checks.py"``; not a package: loaded from its file, once, and named
    after it, with its folder on ``sys.path`` for the scripts that import one another)."""
    import importlib.util

    path = ROOT / path
    name = path.stem
    loaded = sys.modules.get(name)
    if loaded is not None and getattr(loaded, "__file__", None) == str(path):
        return loaded  # once per session: pickled functions are found by name (spawned workers)
    if str(path.parent) not in sys.path:
        sys.path.insert(0, str(path.parent))
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickle look their module up there
    spec.loader.exec_module(module)
    return module


def load_experiment(name):
    """The module of ``experiments/<name>.py`` (see :func:`load_script`)."""
    return load_script(f"experiments/{name}.py")


class IgnoresResetOptions(gym.Wrapper):
    """HP-MountainCar-v0 whose reset drops its options: an env without the reset option
    ``options={"hidden_params": ...}`` (it still reports its parameters in ``info``)."""

    def __init__(self):
        super().__init__(gym.make("HP-MountainCar-v0"))
        self.hidden_param_prior = self.env.unwrapped.hidden_param_prior

    def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=seed)


def ignores_reset_options_id() -> str:
    """The id of :class:`IgnoresResetOptions`, registered on the first call."""
    env_id = "test/IgnoresResetOptions-v0"
    if env_id not in gym.registry:
        gym.register(id=env_id, entry_point=IgnoresResetOptions, max_episode_steps=200)
    return env_id


@dataclass
class Finished:
    """What :func:`run_experiment` or :func:`run_script` saw: the exit status and what the
    script printed."""

    returncode: int
    stdout: str
    stderr: str


def _finished(call):
    """Run ``call()`` as a command line would end: the exit status (its return value, or a
    ``SystemExit``'s code; argparse's usage errors give 2) and what it printed."""
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = call()
        except SystemExit as exit_info:
            code = exit_info.code
    return Finished(0 if code is None else int(code), out.getvalue(), err.getvalue())


def run_experiment(name, argv):
    """Run ``experiments/<name>.py``'s ``main(argv)`` in this process (loaded by
    :func:`load_experiment`), as its command line would: the exit status (argparse's usage
    errors give 2) and what it printed."""
    module = load_experiment(name)
    return _finished(lambda: module.main(list(argv)))


def run_script(path, argv):
    """Run the script at ``path`` (relative to the repository root) as ``python path *argv``
    would, but in this process (``runpy``, as ``__main__``; no second import of torch): the
    exit status and what it printed."""
    import runpy

    def as_main() -> None:
        runpy.run_path(str(ROOT / path), run_name="__main__")

    saved = sys.argv
    sys.argv = [str(ROOT / path), *map(str, argv)]
    try:
        return _finished(as_main)
    finally:
        sys.argv = saved


def copy_run(run: Path, to: Path) -> Path:
    """A writable copy of the run folder ``run`` (e.g. the shared ``quick_run``) at ``to``."""
    shutil.copytree(run, to)
    for path in [to, *to.rglob("*")]:
        path.chmod(path.stat().st_mode | 0o200)
    return to
