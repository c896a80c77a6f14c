"""Train a policy (PPO, SAC or TD3 from stable-baselines3; by default PPO learning a
residual torque on top of AFCAIL), evaluate it against the paper's controllers and print
the comparison (the project's main job).

    python train.py                                   # the headline: PPO residual on AFCAIL
    python train.py --algo sac                        # SAC residual (hyperparams/sac.yml)
    python train.py --base none --out runs/scratch    # PPO from scratch (the ablation)
    python train.py --env-id RRR3TrackPID-v0          # a residual on PID
    python train.py --hyperparams learning_rate 1.0e-4 n_steps 512   # override the file
    python train.py --resume runs/ppo_residual --total-timesteps 2000000  # train on
    python train.py --help

The agent acts in the task ``--env-id`` (default ``RRR3TrackAFCAIL-v0``; ``--base``
overrides its base controller, see :mod:`agents.training`): every 10 ms it adds a residual
torque (``residual_scale`` Nm per action unit) to the base controller's, which runs at every
1 ms physics step. The policy's deterministic action starts at exactly zero (last layer
zeroed), so training starts at the base controller's performance. Each algorithm's
hyperparameters are the env id's entry of ``hyperparams/<algo>.yml`` (rl-zoo3's format;
``python -m rl_zoo3.train --algo ALGO --env ID --gym-packages rrr3_gym --conf-file
hyperparams/ALGO.yml`` reads the same file). The run folder ``--out`` (default
``runs/<algo>_residual`` or ``runs/<algo>_scratch``; never overwritten without
``--overwrite``; a resumed run finishes in its own folder) receives:

========================  ==================================================================
``model.zip``             the SB3 model (the best evaluated one, see ``--keep``)
``vecnormalize.pkl``      its observation normalization statistics
``args.json``             these arguments (resolved hyperparameters included);
                          ``env_kwargs.json``: the ``gym.make("RRR3Track-v0", ...)`` kwargs
``comparison.json``       pid / afc / afcail / <algo>_residual (or _scratch) on the paper's
                          scenario over ``--eval-episodes`` seeded episodes, and the held-out
                          disturbances (``agents.evaluation.METRICS``)
``comparison.md``         the same as tables
``learning_curve.png``    evaluation reward over training, AFCAIL's as a reference line
``trajectory.png``        path and orientation of each policy; ``errors.png``: over time
``checkpoints/``          periodic model + normalization (+ replay buffer) for ``--resume``
``eval/``, ``best/``      EvalCallback's log (returns, RMS position error, wall-clock) and
                          best model; ``tb/``: TensorBoard logs
========================  ==================================================================

Every option is a field of :class:`agents.training.Args` (one documented place; the field
docstrings are the ``--help`` text). In-process: ``import train; train.main(train.Args(...),
callbacks=[...])``.
"""

from __future__ import annotations

import sys

from agents.training import Args, check_args, env_kwargs_of, main, parse_args

__all__ = ["Args", "main", "check_args", "env_kwargs_of"]

if __name__ == "__main__":
    sys.exit(0 if main(parse_args(Args, description=__doc__.split("\n\n")[0])) is not None else 1)
