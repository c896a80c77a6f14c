# Unconstrained PPO on the realistic safe task with the task's own AFCAIL as the residual's
# base, the comparison of PPO-Lagrangian's AFCAIL entry (hyperparams/ppo_lag.yml):
# `train.py --algo ppo --env-id RRR3TrackAFCAILSafeRealistic-v0 --hyperparams-file
# hyperparams/safe_afcail_base/ppo.yml --total-timesteps 100000 --keep last`. The values
# are hyperparams/ppo.yml's RRR3TrackAFCAILRealistic-v0 entry put under the safe id (the
# shipped runs' args.json record them as resolved_hyperparams).
RRR3TrackAFCAILSafeRealistic-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 0.00020554062603827
  n_steps: 256
  batch_size: 256
  n_epochs: 8
  gamma: 0.9745197432348603
  gae_lambda: 0.95
  clip_range: 0.22055267521432875
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: {log_std_init: -1.5, net_arch: {pi: [64, 64], vf: [64, 64]}}
  vec_env_wrapper: agents.training.StartupGate
  callback: agents.training.ZeroResidualInit
