"""How well an HP-UAV-v0 run's world models predict the steps where the pack caps the thrust.

A cold pack (or an empty one) cannot give the thrust the throttle asks for: its voltage sags
under the load and the motors make at most what that voltage sustains
(``gym_hp_envs.uav_dynamics.thrust_and_current``). Those steps are rare in the training data
and the imagined-trajectory check (``docs/method.md``, "Imagined trajectories") misses its
Spearman target on the temperature because of them. This script measures, on held-out
trajectories, the share of capped steps (overall and by temperature octile) and each model's
one-step error on the capped and the other steps:

- ``time_invariant`` and ``baseline``: the run's two world models, each with its running
  memory (the memory after the steps so far, as in training) and, for the time-invariant one,
  also with the trajectory's final memory held at every step (what an imagined rollout holds);
- ``told_mlp`` (with ``--told``): a stateless MLP with the run's decoder and training budget,
  fitted on the run's training data (collected again with its settings) with the true hidden
  parameters appended to every observation (the visible one is observation 13), so that it
  knows both: the error a model that is told the parameters makes.

The error of a step is ``|predicted - real| / delta_std`` of the vertical velocity (the scale
of the models' loss; ``mean_error`` averages it over the 13 state variables).

    python experiments/uav_capped_regime.py runs/uav_temperature --told
    python experiments/uav_capped_regime.py runs/uav_temperature --quick   # a smoke test

Prints the table and writes ``capped_regime.csv`` and ``capped_share.csv`` into ``--out``
(default: the run folder).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch as th

import gym_hp_envs  # noqa: F401  (registers the HP-* ids)
from gym_hp_envs.uav import STATE_DIM, thrust_and_current, vehicle_constants
from sb3_hiddenparam import TimeInvariantWorldModel, TrajectoryDataset, collect_trajectories
from sb3_hiddenparam.analysis import prediction_errors, told_data
from sb3_hiddenparam.io import atomic_write_text
from sb3_hiddenparam.models import MLPWorldModel
from sb3_hiddenparam.pipeline import load_run

#: Seed of the held-out collection (training used the run's seed).
HELD_OUT_SEED = 2002
PARAMETERS = ("payload_mass", "ambient_temperature")
VZ = 8  # the vertical velocity's index in the state


def uav_parameters(data: TrajectoryDataset) -> pd.DataFrame:
    """Payload mass and ambient temperature per trajectory: the hidden ones from
    ``data.hidden_params``, the visible one from observation 13."""
    hidden = data.hidden_params
    columns = {}
    for name in PARAMETERS:
        if hidden is not None and name in hidden.columns:
            columns[name] = hidden[name].to_numpy(dtype=np.float64)
        elif data.obs_dim == STATE_DIM + 1:
            columns[name] = data.observations[:, 0, STATE_DIM].astype(np.float64)
        else:
            raise ValueError(f"the data hold neither a hidden nor a visible {name!r}")
    return pd.DataFrame(columns)


def capped_steps(data: TrajectoryDataset) -> np.ndarray:
    """Boolean ``(N, T)``: the transitions whose thrust the pack capped (False past a
    trajectory's end)."""
    params = uav_parameters(data)
    n, t = data.actions.shape[:2]
    state = data.observations[:, :t, :STATE_DIM].reshape(-1, STATE_DIM).astype(np.float64)
    consts = vehicle_constants(
        np.repeat(params["payload_mass"].to_numpy(), t),
        np.repeat(params["ambient_temperature"].to_numpy(), t),
    )
    cos_tilt = np.cos(state[:, 3]) * np.cos(state[:, 4])
    throttle = np.clip(data.actions.reshape(-1, data.actions.shape[-1])[:, 0], -1.0, 1.0)
    _, _, limited = thrust_and_current(cos_tilt, state[:, 12], consts, throttle)
    return limited.reshape(n, t) & data.transition_mask


def final_memory_errors(model: TimeInvariantWorldModel, data: TrajectoryDataset) -> np.ndarray:
    """One-step errors with each trajectory's final memory held at every step."""
    memory = model.memory(data)
    final = memory[np.arange(len(data)), data.lengths]
    t = data.horizon
    held = np.repeat(final[:, None], t, axis=1)
    predicted = model.predict(data.observations[:, :t], data.actions, held)
    errors = np.abs(predicted.astype(np.float64) - data.observations[:, 1:])
    errors[~data.transition_mask] = np.nan
    return errors


def regime_rows(
    model_name: str,
    memory: str,
    errors: np.ndarray,
    delta_std: np.ndarray,
    capped: np.ndarray,
    mask: np.ndarray,
) -> list[dict]:
    """The mean normalised errors on the capped and on the other steps."""
    normalised = errors[..., :STATE_DIM] / delta_std[:STATE_DIM]
    rows = []
    for regime, where in (("capped", capped), ("not capped", mask & ~capped)):
        rows.append(
            {
                "model": model_name,
                "memory": memory,
                "regime": regime,
                "n_transitions": int(where.sum()),
                "vz_error": float(np.nanmean(normalised[where][:, VZ])),
                "mean_error": float(np.nanmean(normalised[where])),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--held-out", type=int, default=1000, help="held-out trajectories")
    parser.add_argument("--told", action="store_true", help="also fit the told MLP")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--quick", action="store_true", help="2 epochs and 40 held-out trajectories (smoke test)"
    )
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    start = time.perf_counter()
    _, config = load_run(args.run_dir)
    if config.env_id != "HP-UAV-v0":
        parser.error(f"the run must be on HP-UAV-v0, got {config.env_id}")
    models = args.run_dir / "models"
    fitted = {
        name: TimeInvariantWorldModel.load(models / f"{name}_world_model.safetensors")
        for name in ("time_invariant", "baseline")
    }
    collection = config.collection_kwargs()
    n_held_out = 40 if args.quick else args.held_out
    held_out = collect_trajectories(
        config.env_id,
        **{**collection, "n_trajectories": n_held_out, "seed": HELD_OUT_SEED},
        progress_bar=False,
    )
    capped = capped_steps(held_out)
    mask = held_out.transition_mask
    rows = []
    for name, model in fitted.items():
        rows += regime_rows(
            name, "running", prediction_errors(model, held_out), model.delta_std_, capped, mask
        )
    ti = fitted["time_invariant"]
    rows += regime_rows(
        "time_invariant",
        "final, held",
        final_memory_errors(ti, held_out),
        ti.delta_std_,
        capped,
        mask,
    )
    if args.told or args.quick:
        train = collect_trajectories(config.env_id, **collection, progress_bar=False)
        if args.quick:
            train = train[:64]
        told_train = told_data(train)
        settings = MLPWorldModel.matching(ti).get_params()
        settings.update(
            observation_space=told_train.observation_space,
            n_epochs=2 if args.quick else ti.n_epochs,
        )
        mlp = MLPWorldModel(**settings).fit(told_train)
        errors = prediction_errors(mlp, told_data(held_out))
        rows += regime_rows(
            "told_mlp", "none (told the parameters)", errors, mlp.delta_std_, capped, mask
        )
    table = pd.DataFrame(rows)

    temperature = uav_parameters(held_out)["ambient_temperature"].to_numpy()
    edges = np.quantile(temperature, np.linspace(0, 1, 9))
    octile = np.clip(np.searchsorted(edges, temperature, side="right") - 1, 0, 7)
    share = pd.DataFrame(
        [
            {
                "octile": "all" if k < 0 else str(k + 1),
                "temperature_low": float(edges[0 if k < 0 else k]),
                "temperature_high": float(edges[8 if k < 0 else k + 1]),
                "capped_share": float(capped[sel].sum() / max(mask[sel].sum(), 1)),
            }
            for k in range(-1, 8)
            for sel in [np.ones(len(temperature), bool) if k < 0 else octile == k]
        ]
    )
    out = args.out or args.run_dir
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "capped_regime.csv", table.to_csv(index=False))
    atomic_write_text(out / "capped_share.csv", share.to_csv(index=False))
    print(share.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    print(table.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    print(
        f"{n_held_out} held-out trajectories, {time.perf_counter() - start:.0f} s", file=sys.stderr
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
