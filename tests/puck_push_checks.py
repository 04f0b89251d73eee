"""HP-PuckPush-v0's physics checks under the sticky random policy: how often the pusher hits
the puck, and how each hidden parameter shows in the motion.

``test_puck_push_env.py`` runs them on a few hundred episodes; run this file for the figures
of ``docs/environments.md`` (4000 episodes, about half a minute):

    PYTHONPATH=. python tests/puck_push_checks.py

- **Contacts**: the share of 50-step episodes in which the pusher touches the puck (centres
  at most 1 mm further apart than the radii, after any substep).
- **Friction**: a free slide (no pusher contact, both bodies further from the walls than the
  puck can travel in a step, the puck moving at both ends of the step) loses
  ``table_friction * g * dt`` of speed: the episode's median of that deceleration.
- **Mass**: over the steps with a pusher-puck contact (away from the walls), the contact's
  impulse on the pusher is ``J = m_p (command - dv_pusher)`` (the drive's command is known
  from the observation and the action), and the puck takes ``J = m (dv_puck + friction)``:
  the least-squares ``m`` of the episode's contact steps (the friction taken from the
  deceleration above).
- **Identifiability**: a linear regression of each parameter on these two statistics, fitted
  on half of the episodes, R² on the other half (over the episodes where the statistic
  exists), both parameters varying over the default prior.
"""

from __future__ import annotations

import time

import numpy as np

from gym_hp_envs.puck_push import HPPuckPushVectorEnv
from gym_hp_envs.puck_push_physics import (
    DT,
    GRAVITY,
    PUCK_RADIUS,
    PUSHER_MASS,
    PUSHER_RADIUS,
    TABLE_HALF,
    PuckTables,
)
from sb3_hiddenparam.collect import DEFAULT_HOLD_PROBABILITY, make_policy

#: How close the centres must come (beyond the sum of the radii) to count as a contact (m).
CONTACT_TOLERANCE = 1e-3


def sticky_rollouts(n, steps, seed, options=None, **kwargs):
    """``n`` episodes of ``steps`` steps under ``sb3_hiddenparam``'s sticky random policy.

    :return: observations float64 ``(steps + 1, n, 10)``, actions ``(steps, n, 2)``,
        pusher-puck contacts bool ``(steps, n)`` and the hidden parameters (by name, ``(n,)``).
    """
    envs = HPPuckPushVectorEnv(num_envs=n, max_episode_steps=steps + 1, **kwargs)
    obs, info = envs.reset(seed=seed, options=options)
    tables = envs.tables
    touching = np.zeros(n, dtype=bool)

    def after_substep():
        state = tables.state()
        gap = np.hypot(state[:, 0] - state[:, 4], state[:, 1] - state[:, 5])
        touching[:] |= gap <= PUSHER_RADIUS + PUCK_RADIUS + CONTACT_TOLERANCE

    step = tables.step
    tables.step = lambda actions: step(actions, after_substep)  # this instance only
    policy = make_policy(
        "sticky", envs.single_action_space, hold_probability=DEFAULT_HOLD_PROBABILITY
    )
    rng = np.random.default_rng(seed + 1)
    observations, actions, contacts = [obs], [], []
    previous = None
    for _ in range(steps):
        previous = policy(obs, rng, previous)
        touching[:] = False
        obs, *_ = envs.step(previous)
        observations.append(obs)
        actions.append(np.asarray(previous, dtype=np.float64))
        contacts.append(touching.copy())
    params = {name: values.copy() for name, values in info["hidden_params"].items()}
    return np.stack(observations).astype(np.float64), np.stack(actions), np.stack(contacts), params


def _away_from_walls(obs, margin=0.02):
    """Whether both bodies are further from the walls than they can travel in a step,
    ``(steps + 1, n)``."""
    speed = np.maximum(np.hypot(obs[..., 2], obs[..., 3]), np.hypot(obs[..., 6], obs[..., 7]))
    limit = TABLE_HALF - max(PUCK_RADIUS, PUSHER_RADIUS) - margin - speed * DT
    return (np.abs(obs[..., 0:2]).max(axis=-1) < limit) & (
        np.abs(obs[..., 4:6]).max(axis=-1) < limit
    )


def free_deceleration(obs, contacts):
    """The median deceleration of each episode's free slides (m/s², NaN without one), ``(n,)``."""
    speed = np.hypot(obs[..., 6], obs[..., 7])
    away = _away_from_walls(obs)
    free = ~contacts & away[:-1] & away[1:] & (speed[:-1] > 0) & (speed[1:] > 0)
    decel = (speed[:-1] - speed[1:]) / DT
    return np.array(
        [
            np.median(decel[free[:, i], i]) if free[:, i].any() else np.nan
            for i in range(obs.shape[1])
        ]
    )


def contact_mass(obs, actions, contacts, friction):
    """Each episode's least-squares puck mass from its contact steps (kg, NaN without one).

    :param friction: the friction coefficient of each episode, ``(n,)`` (e.g. estimated).
    """
    vp, vq = obs[..., 2:4], obs[..., 6:8]
    command = np.stack(
        [PuckTables.velocity_command(a, v) for a, v in zip(actions, vp[:-1], strict=True)]
    )
    impulse = PUSHER_MASS * (command - np.diff(vp, axis=0))  # on the puck, per kg of pusher
    mean = vq[1:] + vq[:-1]
    heading = mean / np.maximum(np.linalg.norm(mean, axis=-1, keepdims=True), 1e-12)
    sliding = (np.hypot(vq[1:, :, 0], vq[1:, :, 1]) > 0)[..., None]
    dv = np.diff(vq, axis=0) + np.where(
        sliding, friction[None, :, None] * GRAVITY * DT * heading, 0
    )
    away = _away_from_walls(obs)
    use = contacts & away[:-1] & away[1:]
    num = np.where(use, np.einsum("tnk,tnk->tn", impulse, dv), 0.0).sum(axis=0)
    den = np.where(use, np.einsum("tnk,tnk->tn", dv, dv), 0.0).sum(axis=0)
    return np.where(den > 0.05**2, num / np.maximum(den, 1e-12), np.nan)


def heldout_r2(x, y):
    """R² of a linear regression of ``y`` on ``x`` (``(n,)`` or ``(n, k)``), fitted on the
    first half of the rows where ``x`` is finite, on the second half; and that share."""
    x = x.reshape(len(y), -1)
    ok = np.isfinite(x).all(axis=1)
    x, y = np.column_stack([np.ones(ok.sum()), x[ok]]), y[ok]
    half = len(y) // 2
    beta = np.linalg.lstsq(x[:half], y[:half], rcond=None)[0]
    residual = y[half:] - x[half:] @ beta
    return float(1 - residual.var() / y[half:].var()), float(ok.mean())


def statistics(obs, actions, contacts):
    """``(free deceleration, contact mass)`` of each episode, the friction read from the first."""
    decel = free_deceleration(obs, contacts)
    friction = np.nan_to_num(decel / GRAVITY, nan=0.2)
    return decel, contact_mass(obs, actions, contacts, friction)


def main(n=4000, steps=50):
    start = time.perf_counter()
    obs, actions, contacts, params = sticky_rollouts(n, steps, 0)
    hit = contacts.any(axis=0)
    print(f"{n} episodes of {steps} steps, sticky random policy, default prior")
    for t in (5, 10, 25, steps):
        print(
            f"  pusher-puck contact in the first {t} steps: {contacts[:t].any(axis=0).mean():.1%}"
        )
    print(
        f"  contact steps per episode: {contacts.sum(axis=0).mean():.2f} (of those with one: "
        f"{contacts.sum(axis=0)[hit].mean():.2f})"
    )
    decel, mass = statistics(obs, actions, contacts)
    mu, m = params["table_friction"], params["puck_mass"]
    for label, stat in (("free deceleration", decel), ("contact mass", mass)):
        for name, y in (("table_friction", mu), ("puck_mass", m)):
            r2, share = heldout_r2(stat, y)
            print(f"  R² of {name} from the {label}: {r2:.3f} ({share:.0%} of the episodes)")
    print("\nfriction at puck_mass 0.5 (1000 episodes each): median free deceleration")
    for value in (0.05, 0.1, 0.2, 0.3, 0.4):
        o, a, c, _ = sticky_rollouts(
            1000, steps, 1, {"hidden_params": {"table_friction": value, "puck_mass": 0.5}}
        )
        d, est = statistics(o, a, c)
        print(
            f"  {value:4}: {np.nanmedian(d):.4f} m/s² (mu g = {value * GRAVITY:.4f}), "
            f"contact mass {np.nanmedian(est):.3f} kg"
        )
    print("\nmass at table_friction 0.2 (1000 episodes each): median contact mass")
    for value in (0.2, 0.4, 0.6, 0.8, 1.0):
        o, a, c, _ = sticky_rollouts(
            1000, steps, 1, {"hidden_params": {"puck_mass": value, "table_friction": 0.2}}
        )
        d, est = statistics(o, a, c)
        q1, q3 = np.nanpercentile(est, [25, 75])
        print(
            f"  {value:4}: {np.nanmedian(est):.3f} kg (quartiles {q1:.3f}, {q3:.3f}), "
            f"free deceleration {np.nanmedian(d):.4f} m/s²"
        )
    print(f"\n{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
