"""Brax's trainers on the JAX backend (``rrr3_gym.jax``): PPO learning the residual over the
task's base law, and APG (analytic policy gradients through the differentiable env).

    JAX_PLATFORMS=cpu python scripts/train_brax.py --algo ppo --env-id RRR3TrackAFCAIL-v0 \\
        --seed 0 --num-timesteps 200000 --out runs/brax/ppo-afcail/seed0
    JAX_PLATFORMS=cpu python scripts/train_brax.py --algo ppo --env-id RRR3TrackAFCRealistic-v0 ...
    JAX_PLATFORMS=cpu python scripts/train_brax.py --algo apg --env-id RRR3TrackAFCAIL-v0 ...

The run folder (``--out``) gets ``params.pkl`` (the policy's parameters with the observation
normalizer's, as numpy arrays: ``(normalizer_params, policy_params)``) and ``brax_run.json``
(algorithm, env id, seed, network and trainer settings, env steps, wall time, brax's final
metrics, the machine's load). :func:`agents.brax_policy.load_brax_policy` loads it as a
policy of the numba env (the same observation and action), scored by the leaderboard's
evaluation (``python -m agents.brax_policy RUN ...``).

Env steps: PPO's ``num_timesteps`` is rounded up by brax to whole training iterations of
``num_envs x unroll_length x batch_size x num_minibatches / num_envs`` steps; APG's budget is
``policy_updates x num_envs x horizon_length`` steps (``--num-timesteps`` is divided into
updates); the JSON holds the steps the trainer actually took (brax's own count where it
reports one).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import sys
import time
from pathlib import Path

ALGOS = ("ppo", "apg")
PPO_SETTINGS = dict(num_envs=64, unroll_length=16, batch_size=16, num_minibatches=16,
                    num_updates_per_batch=10, learning_rate=3e-4, entropy_cost=0.0,
                    discounting=0.99, gae_lambda=0.95, reward_scaling=0.1,
                    clipping_epsilon=0.2, normalize_observations=True, max_grad_norm=0.5)  # fmt: skip
"""brax PPO settings, as SB3's residual PPO (``hyperparams/ppo.yml``): lr 3e-4, gamma 0.99,
GAE 0.95, clip 0.2, no entropy bonus, gradient norm 0.5, and the same work per sample:
minibatches of 16 robots x 16 steps = 256 transitions (SB3's ``batch_size``), 10 passes
(``n_epochs``) over each batch of 4096. ``reward_scaling`` 0.1 stands in for SB3's reward
normalization (a step earns about 0.9). Measured on ``RRR3TrackAFCAIL-v0``, 500 k steps:
with brax's usual 4 passes over 10240-step batches of 64 x 20 and an entropy bonus (seed 0)
the return fell from the base's 458.9 to 455.0; with these (seeds 0-4) it rose to
476.1-483.9 (brax's deterministic evaluation)."""
APG_SETTINGS = dict(num_envs=16, horizon_length=32, learning_rate=1e-3,
                    normalize_observations=True, max_gradient_norm=1.0)  # fmt: skip
"""brax APG settings: truncated backpropagation through ``horizon_length`` agent steps."""
HIDDEN = (64, 64)
"""Hidden layers of the policy (and PPO's value) network."""
NUM_EVAL_ENVS = 8
RUN_FILE, PARAMS_FILE = "brax_run.json", "params.pkl"


def train(algo: str, env_id: str, seed: int, num_timesteps: int, hidden=HIDDEN,
          overrides: dict | None = None, num_evals: int = 2) -> tuple:  # fmt: skip
    """(params, record): brax's ``ppo.train`` / ``apg.train`` of ``rrr3_gym.jax.make(env_id)``
    for about ``num_timesteps`` env steps, with :data:`PPO_SETTINGS` / :data:`APG_SETTINGS`
    updated by ``overrides`` (e.g. smaller batches for a test), evaluated ``num_evals`` times
    (the first before training; brax's deterministic evaluation on the JAX env, each entry of
    the record's ``progress`` with its ``wall_s``); ``params`` =
    ``(normalizer_params, policy_params)``, ``record`` the run's JSON content."""
    import jax

    import rrr3_gym.jax as rj  # also gives brax 0.14.2 the jax function jax 0.10 removed
    from agents.brax_policy import PPO_NETWORK, network_factory

    network = dict(PPO_NETWORK) if algo == "ppo" else {}

    env = rj.make(env_id)
    progress: list[tuple[int, dict]] = []

    def on_progress(steps, metrics):
        # wall_s: since the trainer's call (its jit included), when this evaluation ended
        entry = {k: float(v) for k, v in metrics.items() if getattr(v, "ndim", 0) == 0}
        progress.append((int(steps), {**entry, "wall_s": time.perf_counter() - t0}))
        print(
            f"[{algo} {env_id} seed {seed}] {int(steps)} steps: eval return "
            f"{metrics.get('eval/episode_reward', float('nan')):.2f}",
            flush=True,
        )

    t0 = time.perf_counter()
    if algo == "ppo":
        from brax.training.agents.ppo import train as ppo

        settings = {**PPO_SETTINGS, **(overrides or {})}
        _, params, metrics = ppo.train(
            environment=env, num_timesteps=num_timesteps, episode_length=env.episode_length,
            num_evals=num_evals, num_eval_envs=NUM_EVAL_ENVS, deterministic_eval=True, seed=seed,
            network_factory=network_factory(algo, hidden, network), progress_fn=on_progress,
            **settings,
        )  # fmt: skip
        params = (params[0], params[1])
    else:
        from brax.training.agents.apg import train as apg

        settings = {**APG_SETTINGS, **(overrides or {})}
        per_update = settings["num_envs"] * settings["horizon_length"]
        updates = max(1, math.ceil(num_timesteps / per_update))
        settings["policy_updates"] = updates
        _, params, metrics = apg.train(
            environment=env, episode_length=env.episode_length, num_evals=num_evals,
            num_eval_envs=NUM_EVAL_ENVS, deterministic_eval=True, seed=seed,
            network_factory=network_factory(algo, hidden, network), progress_fn=on_progress,
            **settings,
        )  # fmt: skip
    wall = time.perf_counter() - t0
    if algo == "ppo":
        env_steps = max(s for s, _ in progress) if progress else None
    else:
        env_steps = settings["policy_updates"] * settings["num_envs"] * settings["horizon_length"]
    import brax

    record = {
        "algo": algo,
        "env_id": env_id,
        "seed": seed,
        "num_timesteps": num_timesteps,
        "env_steps": env_steps,
        "wall_s": wall,
        "hidden": list(hidden),
        "network": network,
        "settings": settings,
        "final_metrics": {k: float(v) for k, v in metrics.items() if getattr(v, "ndim", 0) == 0},
        "progress": progress,
        "device": str(jax.devices()[0]),
        "jax": jax.__version__,
        "brax": getattr(brax, "__version__", "?"),
        "load_average": os.getloadavg(),
    }
    return jax.tree.map(lambda a: __import__("numpy").asarray(a), params), record


def save_run(out: Path, params, record: dict) -> None:
    """``out/params.pkl`` and ``out/brax_run.json``."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / PARAMS_FILE, "wb") as f:
        pickle.dump(params, f)
    (out / RUN_FILE).write_text(json.dumps(record, indent=1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algo", choices=ALGOS, default="ppo")
    ap.add_argument(
        "--env-id",
        default="RRR3TrackAFCAIL-v0",
        help="a registered rrr3_gym id (a residual task: its base law runs under it)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--num-timesteps", type=int, default=200_000, help="env steps (budget)")
    ap.add_argument("--out", required=True, help="the run folder to write")
    ap.add_argument(
        "--set", nargs="+", default=[], metavar="KEY=VALUE",
        help="trainer settings over PPO_SETTINGS / APG_SETTINGS, VALUE as JSON "
        "(e.g. --set entropy_cost=0 num_updates_per_batch=8)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    overrides = {}
    known = PPO_SETTINGS if args.algo == "ppo" else APG_SETTINGS
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or key not in known:
            ap.error(f"--set takes KEY=VALUE with KEY one of {sorted(known)}, got {item!r}")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            ap.error(f"--set {key}: VALUE must be JSON (a number, true/false), got {value!r}")
    if args.num_timesteps < 1:
        ap.error(f"--num-timesteps must be a positive int, got {args.num_timesteps}")
    if args.seed < 0:
        ap.error(f"--seed must be >= 0, got {args.seed}")
    import rrr3_gym

    ids = list(rrr3_gym.TASKS.values()) + list(rrr3_gym.REALISTIC_TASKS.values())
    if args.env_id not in ids:
        ap.error(f"--env-id must be a registered id {ids}, got {args.env_id!r}")
    params, record = train(args.algo, args.env_id, args.seed, args.num_timesteps,
                           overrides=overrides)  # fmt: skip
    save_run(Path(args.out), params, record)
    print(f"wrote {args.out}: {record['env_steps']} env steps in {record['wall_s']:.1f} s",
          file=sys.stderr)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
