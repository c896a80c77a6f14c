# Unconstrained PPO on the realistic safe task with AFC as the residual's base, the
# comparison of PPO-Lagrangian's entry (hyperparams/safe_afc_base/ppo_lag.yml: the same
# values without the Lagrangian keys): `train.py --algo ppo --env-id
# RRR3TrackAFCAILSafeRealistic-v0 --base afc --hyperparams-file
# hyperparams/safe_afc_base/ppo.yml --keep last`. The values are hyperparams/ppo.yml's
# RRR3TrackAFCRealistic-v0 entry (tuned on the unconstrained AFC realistic task) at 400 k
# steps. `--keep last` as PPO-Lagrangian's default: with `--eval-freq 10000000` the
# EvalCallback's only evaluation is step 0's, so "best" would keep the zero residual.
RRR3TrackAFCAILSafeRealistic-v0:
  n_timesteps: !!float 4e5
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 0.0008236400756555738
  n_steps: 256
  batch_size: 256
  n_epochs: 7
  gamma: 0.9619050025447082
  gae_lambda: 0.95
  clip_range: 0.1829323879981047
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: {log_std_init: -1.5, net_arch: {pi: [64, 64], vf: [64, 64]}}
  vec_env_wrapper: agents.training.StartupGate
  callback: agents.training.ZeroResidualInit
