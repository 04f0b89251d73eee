"""HiddenParamVecNormalize: SB3's ``VecNormalize`` that leaves the hidden-parameter features of
:class:`~sb3_hiddenparam.sb3.HiddenParamVecEnv` at their own scale, in either layout."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize

from sb3_hiddenparam.io import load_archive, save_archive
from sb3_hiddenparam.models.base import archive_errors
from sb3_hiddenparam.sb3.layout import FeaturesLayout
from sb3_hiddenparam.type_aliases import PathLike
from sb3_hiddenparam.version import __version__

_ARCHIVE_KIND = "HiddenParamVecNormalize"
#: the keyword arguments of ``VecNormalize`` that :meth:`HiddenParamVecNormalize.save` keeps
_SETTINGS = ("training", "norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")


class HiddenParamVecNormalize(VecNormalize):
    """
    ``VecNormalize`` around a :class:`~sb3_hiddenparam.sb3.HiddenParamVecEnv` that normalises the
    env's observation and leaves the features as they are (normalised to unit variance with the
    rest, the features hurt the policy: their scale carries the parameter distances).

    - Dict layout: it is ``VecNormalize(..., norm_obs_keys=[observation_key])``.
    - Flat layout (one Box, ``"MlpPolicy"``, no Dict overhead): it normalises the first
      ``observation_dim`` entries of each observation, the env's, and passes the features
      through. The running statistics still cover the whole observation (as SB3 updates
      them); those of the features are never used.

    Everything else is SB3's: the same arguments, rewards, ``get_original_obs``, ``training``,
    ``sync_envs_normalization`` (for an ``EvalCallback``'s env wrapped the same way)::

        venv = HiddenParamVecNormalize(
            HiddenParamVecEnv(make_vec_env(env_id, n_envs=8), world_model, embedder,
                              observation_layout="flat")
        )
        model = PPO("MlpPolicy", venv)

    :meth:`save` and :meth:`load` keep the statistics and settings as safetensors and JSON (no
    pickle, so loading runs no code from the file); SB3's pickle ``VecNormalize.save`` works too.

    :param venv: a ``VecEnv`` with a :class:`~sb3_hiddenparam.sb3.HiddenParamVecEnv` in it (the
        outermost one sets the layout)
    :param kwargs: ``VecNormalize``'s arguments (``training``, ``norm_obs``, ``norm_reward``,
        ``clip_obs``, ``clip_reward``, ``gamma``, ``epsilon``); ``norm_obs_keys`` is set from
        the layout
    :raises ValueError: if ``venv`` holds no ``HiddenParamVecEnv``, or ``norm_obs_keys`` is
        given
    """

    def __init__(self, venv: VecEnv, **kwargs: Any) -> None:
        if "norm_obs_keys" in kwargs:
            raise ValueError(
                "HiddenParamVecNormalize sets norm_obs_keys from the wrapper's layout (the "
                f"env's observation only), got norm_obs_keys={kwargs['norm_obs_keys']!r}; use "
                "VecNormalize to choose the keys yourself"
            )
        #: where the features are (the layout of the ``HiddenParamVecEnv`` inside)
        self.features_layout = features_layout_of(venv)
        keys = (
            [self.features_layout.observation_key] if self.features_layout.kind == "dict" else None
        )
        super().__init__(venv, norm_obs_keys=keys, **kwargs)

    def _normalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        """The flat layout's env observation normalised and clipped, its features as they are
        (a Dict's observation key: SB3's normalisation)."""
        if self.features_layout.kind == "dict":
            return super()._normalize_obs(obs, obs_rms)
        width = self.features_layout.observation_dim
        out = np.array(obs, dtype=np.float32)
        scale = np.sqrt(obs_rms.var[:width] + self.epsilon)
        out[..., :width] = np.clip(
            (obs[..., :width] - obs_rms.mean[:width]) / scale, -self.clip_obs, self.clip_obs
        )
        return out

    def _unnormalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        """Undo :meth:`_normalize_obs` (up to its clipping)."""
        if self.features_layout.kind == "dict":
            return super()._unnormalize_obs(obs, obs_rms)
        width = self.features_layout.observation_dim
        out = np.array(obs, dtype=np.float64)
        out[..., :width] = obs[..., :width] * np.sqrt(obs_rms.var[:width] + self.epsilon)
        out[..., :width] += obs_rms.mean[:width]
        return out

    def _observation_stats(self) -> RunningMeanStd:
        """The running statistics of the env's observation (a Dict's observation key)."""
        stats: Any = self.obs_rms
        if isinstance(stats, dict):
            return stats[self.features_layout.observation_key]
        return stats

    # ------------------------------------------------------------------ files
    def save(self, save_path: PathLike) -> None:
        """
        Save the running statistics and the settings as one safetensors archive (atomic, no
        pickle). The env is not saved: pass one to :meth:`load`.

        :param save_path: destination file (e.g. ``vec_normalize.safetensors``)
        """
        arrays = {
            "ret_mean": np.asarray(self.ret_rms.mean),
            "ret_var": np.asarray(self.ret_rms.var),
        }
        counts = {"ret": float(self.ret_rms.count)}
        if self.norm_obs:
            stats = self._observation_stats()
            arrays |= {"obs_mean": np.asarray(stats.mean), "obs_var": np.asarray(stats.var)}
            counts["obs"] = float(stats.count)
        settings = {key: getattr(self, key) for key in _SETTINGS}
        metadata = {
            "settings": settings,
            "counts": counts,
            "features_layout": self.features_layout.to_dict(),
            "sb3_hiddenparam_version": __version__,
        }
        save_archive(save_path, _ARCHIVE_KIND, arrays, metadata)

    @classmethod
    def load(cls, load_path: PathLike, venv: VecEnv) -> HiddenParamVecNormalize:
        """
        Load a normaliser saved by :meth:`save` around ``venv`` (like ``VecNormalize.load``;
        arrays and JSON only).

        :param load_path: the archive
        :param venv: the ``VecEnv`` to wrap, with the ``HiddenParamVecEnv`` of the same layout
        :return: the normaliser, with the saved statistics and settings
        :raises ValueError: if the file is not such an archive, or its layout is not ``venv``'s
            (the message names both)
        """
        arrays, metadata = load_archive(load_path, _ARCHIVE_KIND)
        with archive_errors(load_path, _ARCHIVE_KIND):
            saved = FeaturesLayout(**metadata["features_layout"])
            settings = dict(metadata["settings"])
            counts = dict(metadata["counts"])
        normalize = cls(venv, **settings)
        if normalize.features_layout != saved:
            raise ValueError(
                f"{load_path} was saved around features_layout {saved}, but the venv's is "
                f"{normalize.features_layout}: wrap a HiddenParamVecEnv of the same layout and "
                "sizes"
            )
        with archive_errors(load_path, _ARCHIVE_KIND):
            normalize.ret_rms.mean = np.asarray(arrays["ret_mean"], dtype=np.float64)
            normalize.ret_rms.var = np.asarray(arrays["ret_var"], dtype=np.float64)
            normalize.ret_rms.count = counts["ret"]
            if normalize.norm_obs:
                stats = normalize._observation_stats()
                stats.mean = np.asarray(arrays["obs_mean"], dtype=np.float64)
                stats.var = np.asarray(arrays["obs_var"], dtype=np.float64)
                stats.count = counts["obs"]
        return normalize


def features_layout_of(venv: VecEnv) -> FeaturesLayout:
    """
    The features layout of the outermost ``HiddenParamVecEnv`` in a chain of ``VecEnv`` wrappers.

    :param venv: the vectorized env
    :return: its ``features_layout``
    :raises ValueError: if there is none (naming the wrappers found)
    """
    from sb3_hiddenparam.sb3.wrapper import HiddenParamVecEnv

    chain, current = [], venv
    while True:
        chain.append(type(current).__name__)
        if isinstance(current, HiddenParamVecEnv):
            return current.features_layout
        if not isinstance(current, VecEnvWrapper):
            break
        current = current.venv
    raise ValueError(
        f"HiddenParamVecNormalize needs a HiddenParamVecEnv inside it, got {' > '.join(chain)}: "
        "wrap in this order, HiddenParamVecNormalize(HiddenParamVecEnv(venv, world_model, "
        "embedder))"
    )
