"""Rendering of every registered env: frames, vector envs, windows, SB3 and videos.

Headless: ``conftest.py`` sets ``SDL_VIDEODRIVER=dummy`` (pygame windows open offscreen) and
``MUJOCO_GL=egl`` (MuJoCo renders offscreen). Tests that need MuJoCo's offscreen rendering
skip, naming ``MUJOCO_GL``, where no OpenGL backend works; a MuJoCo ``"human"`` window needs a
display, and without one its clear error is tested instead.
"""

import pickle
import sys

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import (
    ENV_IDS,
    ROOT,
    actions,
    mujoco_render_error,
    needs_window,
    run_script,
    uses_mujoco,
)
from gymnasium.envs.registration import load_env_creator
from stable_baselines3.common.env_util import make_vec_env

from gym_hp_envs.core.headless import default_mujoco_gl, has_display
from gym_hp_envs.uav.rendering import FRAME_SHAPE, TRAIL_LENGTH


def offscreen(env_id):
    """Skip, naming ``MUJOCO_GL``, if ``env_id`` renders with MuJoCo and MuJoCo cannot."""
    if uses_mujoco(env_id) and mujoco_render_error():
        pytest.skip(mujoco_render_error())


def is_frame(frame):
    return (
        isinstance(frame, np.ndarray)
        and frame.dtype == np.uint8
        and frame.ndim == 3
        and frame.shape[2] == 3
        and frame.std() > 0
    )


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rgb_array_frame_shows_the_state(env_id):
    offscreen(env_id)
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert is_frame(first)
    env.reset(seed=1)  # another start: another picture of the same size
    second = env.render()
    assert is_frame(second) and second.shape == first.shape
    assert not np.array_equal(first, second)
    for action in actions(env.action_space, 3, seed=0):
        env.step(action)
    assert env.render().shape == first.shape
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_renders_one_frame_per_sub_env(env_id):
    offscreen(env_id)
    single = gym.make(env_id, render_mode="rgb_array")
    single.reset(seed=0)
    shape = single.render().shape
    single.close()
    envs = gym.make_vec(env_id, num_envs=3, render_mode="rgb_array")
    envs.reset(seed=0)
    for _ in range(2):
        frames = envs.render()
        assert isinstance(frames, tuple) and len(frames) == 3
        assert all(is_frame(frame) and frame.shape == shape for frame in frames)
        envs.step(envs.action_space.sample())
    envs.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render_without_a_render_mode_warns(env_id):
    spec = gym.spec(env_id)
    env = load_env_creator(spec.entry_point)()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert env.render() is None
    envs = load_env_creator(spec.vector_entry_point)(num_envs=2)
    envs.reset(seed=0)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert envs.render() is None


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_human_render_mode(env_id):
    env = gym.make(env_id, render_mode="human")
    if needs_window(env) and not has_display():
        with pytest.raises(RuntimeError, match=r"needs a display.*DISPLAY"):
            env.reset(seed=0)  # reset renders in "human" mode
        return
    env.reset(seed=0)
    for action in actions(env.action_space, 2, seed=0):
        env.step(action)
    assert env.render() is None
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_vec_env_with_sb3_defaults(env_id):
    offscreen(env_id)
    venv = make_vec_env(env_id, n_envs=2, seed=0)
    assert venv.render_mode == "rgb_array"
    obs = venv.reset()
    assert obs.shape == (2, *venv.observation_space.shape)
    venv.step(np.stack(actions(venv.action_space, 2, seed=0)))
    assert is_frame(venv.render())  # SB3 tiles the sub-envs' frames
    venv.close()


def test_record_video_example(tmp_path):
    pytest.importorskip("moviepy")
    for env_id in ENV_IDS:
        offscreen(env_id)
    result = run_script("examples/record_video.py", ["--quick", "--out", tmp_path])
    assert result.returncode == 0, result.stderr[-2000:]
    from moviepy import VideoFileClip

    for env_id in ENV_IDS:
        path = tmp_path / f"{env_id}-step-0-to-step-10.mp4"
        assert f"{env_id}: {path}" in result.stdout
        clip = VideoFileClip(str(path))
        env = gym.make(env_id, render_mode="rgb_array")
        env.reset(seed=0)
        height, width, _ = env.render().shape
        env.close()
        assert tuple(clip.size) == (width, height) and clip.n_frames >= 10
        clip.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_docs_hold_a_frame_of_every_env(env_id):
    from matplotlib import image

    path = ROOT / "docs" / "_static" / f"render_{env_id}.png"
    assert path.is_file(), f"run scripts/render_frames.py to save {path.name}"
    offscreen(env_id)
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    assert image.imread(path).shape[:2] == env.render().shape[:2]
    env.close()


def test_default_mujoco_gl(monkeypatch):
    for name in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert not has_display()
    assert default_mujoco_gl() == "egl"  # headless: EGL
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert default_mujoco_gl() == "osmesa"  # a user's choice is kept
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.setenv("DISPLAY", ":0")
    assert has_display() and default_mujoco_gl() is None  # GLFW, MuJoCo's default
    monkeypatch.delenv("DISPLAY")
    monkeypatch.setattr(sys, "platform", "darwin")
    assert has_display() and default_mujoco_gl() is None


# ---------------------------------------------------------------- the UAV's own renderer
def test_uav_frame_and_track():
    env = gym.make("HP-UAV-v0", render_mode="rgb_array")
    env.reset(seed=0)
    unwrapped = env.unwrapped
    assert env.render().shape == FRAME_SHAPE
    assert len(unwrapped._trails[0]) == 1
    for action in actions(env.action_space, 5, seed=0):
        env.step(action)
    track = np.array(unwrapped._trails[0])
    np.testing.assert_array_equal(track[-1], unwrapped.state[:3])
    assert track.shape == (6, 3)
    clone = pickle.loads(pickle.dumps(env))  # the renderer is dropped, the track kept
    np.testing.assert_array_equal(env.render(), clone.render())
    env.reset()
    assert len(unwrapped._trails[0]) == 1
    for _ in range(TRAIL_LENGTH + 5):
        unwrapped._record_trails(unwrapped._state)
    assert len(unwrapped._trails[0]) == TRAIL_LENGTH
    env.close()
    plain = gym.make("HP-UAV-v0")  # no render mode: no track is kept
    plain.reset(seed=0)
    plain.step(plain.action_space.sample())
    assert len(plain.unwrapped._trails[0]) == 0


def test_uav_vector_tracks_restart_at_autoreset():
    envs = gym.make_vec("HP-UAV-v0", num_envs=2, max_episode_steps=3, render_mode="rgb_array")
    envs.reset(seed=0)
    trails = envs.unwrapped._trails
    for _ in range(3):
        envs.step(np.zeros((2, 4)))
    assert [len(trail) for trail in trails] == [4, 4]
    envs.step(np.zeros((2, 4)))  # the autoreset step: new episodes, new tracks
    assert [len(trail) for trail in trails] == [1, 1]
    np.testing.assert_array_equal(trails[1][0], envs.unwrapped.state[:3, 1])
    envs.close()


def test_uav_frame_marks_data_collection():
    """The vehicle turns green in the collection zone, and the status line says so."""
    env = gym.make("HP-UAV-v0", render_mode="rgb_array").unwrapped
    env.reset(seed=0)
    away = env.render()
    state = env.state.copy()
    state[:3] = (0.0, 0.0, 10.0)  # over the target centre at 10 m: collecting
    env.state = state
    inside = env.render()
    green = np.all(inside == (20, 140, 20), axis=2).sum()
    assert green > 50 and np.all(away == (20, 140, 20), axis=2).sum() < green / 10
