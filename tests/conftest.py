"""Shared fixtures: one tiny HP-MountainCar dataset, two tiny world models and an embedder."""

import os

# Rendering in the tests needs no display: set before pygame or MuJoCo is imported.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # pygame "human" windows, offscreen
os.environ.setdefault("MUJOCO_GL", "egl")  # MuJoCo offscreen rendering (else GLFW, a window)
# One thread per library in each worker and in the subprocesses the tests start, set before
# NumPy, torch or scikit-learn load their OpenMP and BLAS runtimes: two workers share two
# cores, and threads beyond the cores spin (a t-SNE test took 5 times longer beside a busy core).
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

from types import MappingProxyType

import pytest
import torch as th
from threadpoolctl import threadpool_limits

import gym_hp_envs  # noqa: F401  (registers HP-MountainCar-v0)
from sb3_hiddenparam import (
    LatentBisimEmbedder,
    TimeInvariantWorldModel,
    TrajectoryDataset,
    collect_trajectories,
)

ENV_ID = "HP-MountainCar-v0"
N_TRAJECTORIES = 48
HORIZON = 8

#: A world model small enough to fit in a fraction of a second on one CPU thread.
TINY_WORLD_MODEL = MappingProxyType(
    {
        "hidden_size": 8,
        "encoder_sizes": (16,),
        "decoder_sizes": (16,),
        "embed_size": 16,
        "batch_size": 16,
        "n_epochs": 2,
        "learning_rate": 1e-2,
        "device": "cpu",
        "progress_bar": False,
    }
)
#: A matching tiny embedder.
TINY_EMBEDDER = MappingProxyType(
    {
        "embedding_dim": 4,
        "n_memories": 64,
        "n_state_action_pairs": 16,
        "hidden_sizes": (16,),
        "batch_size": 32,
        "n_steps": 20,
        "learning_rate": 1e-2,
        "progress_bar": False,
    }
)


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    """Keep torch and the libraries already loaded (``threadpoolctl``) on one thread: the
    tests share two cores with other work."""
    previous = th.get_num_threads()
    th.set_num_threads(1)
    with threadpool_limits(limits=1):
        yield
    th.set_num_threads(previous)


@pytest.fixture(scope="session")
def wm_kwargs() -> MappingProxyType:
    """Keyword arguments of a tiny :class:`TimeInvariantWorldModel` (read-only: spread them)."""
    return TINY_WORLD_MODEL


@pytest.fixture(scope="session")
def embedder_kwargs() -> MappingProxyType:
    """Keyword arguments of a tiny :class:`LatentBisimEmbedder` (read-only: spread them)."""
    return TINY_EMBEDDER


@pytest.fixture(scope="session")
def hp_data() -> TrajectoryDataset:
    """48 sticky-policy trajectories of 8 transitions from HP-MountainCar-v0 (read-only)."""
    return collect_trajectories(
        ENV_ID, N_TRAJECTORIES, HORIZON, policy="sticky", seed=0, progress_bar=False
    )


def _fit(data: TrajectoryDataset, time_invariant: bool) -> TimeInvariantWorldModel:
    return TimeInvariantWorldModel(
        data.observation_space,
        data.action_space,
        time_invariant=time_invariant,
        seed=0,
        **TINY_WORLD_MODEL,
    ).fit(data)


@pytest.fixture(scope="session")
def baseline_model(hp_data) -> TimeInvariantWorldModel:
    """A tiny world model fitted without the permuted-memory loss (do not refit it)."""
    return _fit(hp_data, time_invariant=False)


@pytest.fixture(scope="session")
def ti_model(hp_data) -> TimeInvariantWorldModel:
    """A tiny time-invariant world model (do not refit it)."""
    return _fit(hp_data, time_invariant=True)


@pytest.fixture(scope="session")
def embedder(hp_data, ti_model) -> LatentBisimEmbedder:
    """A tiny embedder fitted on ``ti_model`` (do not refit it)."""
    return LatentBisimEmbedder(ti_model, seed=0, **TINY_EMBEDDER).fit(hp_data)


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory):
    """A finished ``--quick`` run of HP-MountainCar-v0 (the default settings, seed 0), made once
    per test process and shared: its folder is read-only (``env_helpers.copy_run`` gives a
    writable copy)."""
    from sb3_hiddenparam.pipeline import default_config, run_pipeline

    out = tmp_path_factory.mktemp("shared") / "mountain_car"
    run_pipeline(default_config(ENV_ID, quick=True), out, progress_bar=False)
    for path in sorted(out.rglob("*"), reverse=True):  # files first, then their folders
        path.chmod(path.stat().st_mode & ~0o222)
    out.chmod(out.stat().st_mode & ~0o222)
    return out
