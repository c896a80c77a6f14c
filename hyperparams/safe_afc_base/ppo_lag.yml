# PPO-Lagrangian on the realistic safe task with AFC as the residual's base instead of the
# task's own AFCAIL (`train.py --algo ppo_lag --cost-limit 25 --env-id
# RRR3TrackAFCAILSafeRealistic-v0 --base afc --hyperparams-file
# hyperparams/safe_afc_base/ppo_lag.yml`). Why AFC: AFC alone keeps the budget on this task
# (episode cost 10.5 <= 25, the highest classical return, 418.4) while AFCAIL alone costs
# 88.7, so the constrained learner starts inside the budget. On AFCAIL the exploring
# policy's training episodes cost 228-350 (mean of the last 100, per seed) against the
# scored deterministic policy's 14-85, and the multiplier overshot (docs/agents.md); on AFC
# the last 100 training episodes cost 14.6-20.4 on average (10 seeds at 100 k steps) and
# the multiplier ended at 0 in every seed. The PPO values are PPO's tuned ones on the
# unconstrained AFC realistic task (hyperparams/ppo.yml, RRR3TrackAFCRealistic-v0); the
# Lagrangian keys are hyperparams/ppo_lag.yml's (OmniSafe's PID-Lagrangian defaults).
RRR3TrackAFCAILSafeRealistic-v0:
  n_timesteps: !!float 1e6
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
  cost_gamma: null
  cost_gae_lambda: null
  lagrangian_kp: 0.1
  lagrangian_ki: 0.01
  lagrangian_kd: 0.01
  initial_lagrange_multiplier: 0.0
  vec_env_wrapper: agents.training.StartupGate
  callback: agents.training.ZeroResidualInit
