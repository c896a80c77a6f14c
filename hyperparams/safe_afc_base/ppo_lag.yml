# PPO-Lagrangian on the realistic safe task with AFC as the residual's base instead of the
# task's own AFCAIL (`train.py --algo ppo_lag --cost-limit 25 --env-id
# RRR3TrackAFCAILSafeRealistic-v0 --base afc --hyperparams-file
# hyperparams/safe_afc_base/ppo_lag.yml`). Why AFC: AFC alone is feasible on this task
# (episode cost 10.5 <= 25, the highest classical return, 418.4) while AFCAIL alone costs
# 88.7, so the constrained learner starts inside the budget and its multiplier only has to
# hold it there; with a zero-initialized residual, exploration noise of std 0.22 action
# units costs 16.9 per training episode on AFC (13.4 without noise; 16 robots seeded 2000),
# so the training episodes' cost the multiplier sees is close to the scored deterministic
# policy's. The PPO values are PPO's tuned ones on the unconstrained AFC realistic task
# (hyperparams/ppo.yml, RRR3TrackAFCRealistic-v0); the Lagrangian keys are
# hyperparams/ppo_lag.yml's (OmniSafe's PID-Lagrangian defaults).
RRR3TrackAFCAILSafeRealistic-v0: &afc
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
