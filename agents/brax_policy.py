"""A policy trained by brax on the JAX backend (``scripts/train_brax.py``) as a policy of the
numba env: the same observation and action, so the project's evaluation
(:func:`agents.evaluation.evaluate`) and the leaderboard's statistics score it beside the
SB3 runs.

    from agents.brax_policy import load_brax_policy
    policy = load_brax_policy("runs/brax/ppo-afcail/seed0")
    evaluate(policy, policy.config)                      # the numba env, its task

    python -m agents.brax_policy RUN [RUN ...] [--scenarios paper] [--json out.json]

The action is the policy's deterministic one, the mode of its distribution: the mean
clipped to [-1, 1] for the Gaussian of :data:`PPO_NETWORK` (as the env clips it),
``tanh(mean)`` for brax's default tanh-normal and APG (``predict`` ignores
``deterministic=False``: a brax policy has no sampling key here). The observation goes in
raw, as the numba env gives it: the run's own
normalizer (brax's running statistics, saved with the parameters) is part of the network.
No start-up gate (:func:`agents.policy.startup_gate`) is applied: the brax policy was
trained without one.
"""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import numpy as np

from agents.evaluation import task_config
from rrr3_gym.errors import InvalidInputError

__all__ = ["BraxPolicy", "load_brax_policy", "score_runs", "network_factory", "PPO_NETWORK"]

RUN_FILE, PARAMS_FILE = "brax_run.json", "params.pkl"
"""The run folder's files (``scripts/train_brax.py``)."""


PPO_NETWORK = {
    "distribution_type": "normal",
    "noise_std_type": "log",
    "init_noise_std": math.exp(-1.5),
    "activation": "tanh",
    "zero_mean_init": True,
}
"""The PPO policy of ``scripts/train_brax.py`` as SB3's residual policy
(``hyperparams/ppo.yml``): a Gaussian (``"normal"``; the env clips the action to [-1, 1]) with
a state-independent std starting at exp(-1.5) = 0.22 action units (SB3's ``log_std_init``
-1.5), tanh hidden layers (SB3's MlpPolicy), and the mean's last layer zero at the start, so
that the first policy is the zero residual: the base law alone (SB3's ``ZeroResidualInit``).
A run's ``brax_run.json`` records the ``network`` it trained with; a run without one (older
runs) used brax's defaults (tanh-normal, silu, std 1)."""

_ACTIVATIONS = ("tanh", "silu", "relu", "elu")


def network_factory(algo: str, hidden, network: dict | None = None):
    """brax's network factory of ``algo`` ("ppo" or "apg") with ``hidden`` layers and, for
    PPO, the policy ``network`` (:data:`PPO_NETWORK`'s keys; ``{}``: brax's defaults): the
    one call that both training (``scripts/train_brax.py``) and loading make."""
    import functools

    if algo == "ppo":
        import jax
        from brax.training.agents.ppo import networks as N

        kwargs = dict(network or {})
        zero = kwargs.pop("zero_mean_init", False)
        if "activation" in kwargs:
            name = kwargs.pop("activation")
            if name not in _ACTIVATIONS:
                raise InvalidInputError(f"network activation must be one of {_ACTIVATIONS}, "
                                        f"got {name!r}")  # fmt: skip
            kwargs["activation"] = getattr(jax.nn, name)
        if zero:
            kwargs["mean_kernel_init_fn"] = lambda: jax.nn.initializers.zeros
        return functools.partial(N.make_ppo_networks, policy_hidden_layer_sizes=tuple(hidden),
                                 value_hidden_layer_sizes=tuple(hidden), **kwargs)  # fmt: skip
    if algo == "apg":
        from brax.training.agents.apg import networks as N

        return functools.partial(N.make_apg_networks, hidden_layer_sizes=tuple(hidden))
    raise InvalidInputError(f"the run's algo must be 'ppo' or 'apg', got {algo!r}")


def _network(algo: str, obs_size: int, hidden, network: dict | None):
    """The inference function of the brax network of ``algo`` rebuilt as
    ``scripts/train_brax.py`` made it (observation normalization on)."""
    import importlib

    from brax.training.acme import running_statistics

    make = network_factory(algo, hidden, network)  # validates algo
    nets = make(obs_size, 3, preprocess_observations_fn=running_statistics.normalize)
    return importlib.import_module(f"brax.training.agents.{algo}.networks").make_inference_fn(nets)


class BraxPolicy:
    """A brax-trained policy with SB3's ``predict`` on the numba env's raw observations.

    Attributes:
        record: the run's ``brax_run.json`` (algo, env id, seed, env steps, wall time).
        config: the :class:`~rrr3_gym.envs.configs.EnvConfig` of the task it acts in (the
            registered id's: its base law, realism), for :func:`agents.evaluation.evaluate`.
        obs_dim: observation entries (the id's ``observation_size``).
    """

    def __init__(self, params, record: dict) -> None:
        import jax

        import rrr3_gym.jax  # noqa: F401  (x64: the same float64 inputs as in training)

        self.record = dict(record)
        self.env_id = record["env_id"]
        self.config = task_config(self.env_id)
        self.obs_dim = int(np.asarray(params[0].mean).shape[-1])
        self.params = params
        make_policy = _network(record["algo"], self.obs_dim, record["hidden"],
                               record.get("network", {}))  # fmt: skip
        policy = make_policy(params, deterministic=True)
        key = jax.random.PRNGKey(0)  # unused by the deterministic action
        self._act = jax.jit(lambda obs: policy(obs, key)[0])
        self.jax_policy = policy
        """brax's own ``policy(obs, key) -> (action, extras)`` (deterministic)."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """``(actions, None)`` for raw observations ``(obs_dim,)`` or ``(n, obs_dim)``: the
        deterministic action in [-1, 1] (module docstring)."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.obs_dim:
            raise InvalidInputError(
                f"observation must have shape ({self.obs_dim},) or (n, {self.obs_dim}) (the "
                f"observation of {self.env_id}), got {obs.shape}"
            )
        if not np.all(np.isfinite(obs)):
            raise InvalidInputError("observation must be finite")
        # a Gaussian policy's mean may leave the action box: the env clips it the same way
        actions = np.clip(np.asarray(self._act(np.atleast_2d(obs)), dtype=np.float64), -1, 1)
        return (actions[0] if obs.ndim == 1 else actions), None


def load_brax_policy(run_dir) -> BraxPolicy:
    """The :class:`BraxPolicy` of a ``scripts/train_brax.py`` run folder (``params.pkl`` and
    ``brax_run.json``); InvalidInputError naming the folder if either is missing."""
    run = Path(run_dir)
    missing = [n for n in (RUN_FILE, PARAMS_FILE) if not (run / n).is_file()]
    if missing:
        raise InvalidInputError(
            f"run_dir must be a scripts/train_brax.py run folder with {RUN_FILE} and "
            f"{PARAMS_FILE}; {run} lacks {missing}"
        )
    record = json.loads((run / RUN_FILE).read_text())
    # before the unpickling imports brax (whose import starts JAX's backend): rrr3_gym.jax
    # sets its XLA flag and x64 first
    import rrr3_gym.jax  # noqa: F401

    with open(run / PARAMS_FILE, "rb") as f:
        params = pickle.load(f)
    return BraxPolicy(params, record)


def score_runs(run_dirs, scenarios=("paper",), n_episodes: int = 10, seed: int = 1000,
               reps: int = 2000) -> dict:  # fmt: skip
    """The leaderboard's cells of the brax runs ``run_dirs`` (the seeds of one policy: the
    same algo and id), scenario by scenario: each run evaluated on ``n_episodes`` episodes
    seeded from ``seed`` (the leaderboard's defaults) in its task x the scenario
    (:func:`agents.leaderboard.scenario_config`), the IQM and 95 % stratified-bootstrap
    interval over the runs of the RMS position error [mm] and of the return, and AFCAIL's
    (the reference's) RMS error on the same task x scenario; with the runs' env steps and
    wall times."""
    from agents import leaderboard as LB
    from agents.evaluation import evaluate

    policies = [load_brax_policy(r) for r in run_dirs]
    if not policies:
        raise InvalidInputError("run_dirs must name at least one brax run folder")
    kinds = {(p.record["algo"], p.env_id) for p in policies}
    if len(kinds) != 1:
        raise InvalidInputError(f"run_dirs must be seeds of one policy (algo, env id), got {kinds}")
    zero = LB._ZeroResidual(n_episodes, seed)
    cells = {}
    for s in scenarios:
        config = LB.scenario_config(policies[0].config, s)
        runs = [LB._episode_stats(evaluate(p, config, n_episodes=n_episodes, seed=seed))
                for p in policies]  # fmt: skip
        cell = LB._scenario_cell(runs, reps, seed)
        ref = LB._reference_task(policies[0].config)
        cell["afcail_rms_position_error_mm"] = zero(LB.scenario_config(ref, s))[
            "rms_position_error_mm"
        ]
        cells[s] = cell
    algo, env_id = kinds.pop()
    return {
        "algo": algo,
        "env_id": env_id,
        "runs": [str(r) for r in run_dirs],
        "seeds": [p.record["seed"] for p in policies],
        "env_steps": [p.record["env_steps"] for p in policies],
        "wall_s": [p.record["wall_s"] for p in policies],
        "n_episodes": n_episodes,
        "seed": seed,
        "scenarios": cells,
    }


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="Score brax run folders with the leaderboard's "
                                 "evaluation (the numba env).")  # fmt: skip
    ap.add_argument("runs", nargs="+", help="run folders of one policy (its seeds)")
    ap.add_argument("--scenarios", nargs="+", default=["paper"])
    ap.add_argument("--n-episodes", type=int, default=10)
    ap.add_argument("--json", help="write the result to this file")
    args = ap.parse_args(argv)
    res = score_runs(args.runs, args.scenarios, n_episodes=args.n_episodes)
    for s, cell in res["scenarios"].items():
        rms = cell["rms_position_error_mm"]
        print(f"{res['algo']} {res['env_id']} {s}: RMS error IQM {rms['iqm']:.3f} mm "
              f"CI {rms['ci']} per run {[round(v, 3) for v in rms['per_run']]}; AFCAIL "
              f"{cell['afcail_rms_position_error_mm']:.3f} mm; failures {cell['failures']}")  # fmt: skip
    print(f"env steps {res['env_steps']}, wall s {[round(w, 1) for w in res['wall_s']]}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
