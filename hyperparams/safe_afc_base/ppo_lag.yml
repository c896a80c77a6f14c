# PPO-Lagrangian on the realistic safe task with AFC as the residual's base instead of the
# task's own AFCAIL (`train.py --algo ppo_lag --cost-limit 25 --env-id
# RRR3TrackAFCAILSafeRealistic-v0 --base afc --hyperparams-file
# hyperparams/safe_afc_base/ppo_lag.yml`). Why AFC: it has the highest classical return
# (418.4) and, behind the safety filter, is the only classical entry that keeps the budget
# (17.1), so a residual on it starts from the best law; AFC alone costs 76.5 (its joint
# speeds), AFCAIL alone 136.1. The PPO values are PPO's tuned ones on the unconstrained
# AFC realistic task (hyperparams/ppo.yml, RRR3TrackAFCRealistic-v0) at 400 k steps.
# The multiplier's gains are slower than hyperparams/ppo_lag.yml's (OmniSafe's 0.1 /
# 0.01 / 0.01): with those, λ rose to 18-20 in 100 k steps while the exploring policy's
# episodes cost 60-100, the combined advantage (A_r - λ A_c) / (1 + λ) all but dropped the
# reward, and the deterministic policy ended far inside the budget with a low return (2
# pilot seeds: cost 9.1 / 9.4, return 388.7 / 394.0; at 300 k steps 9.2 / 400.7). With
# kp 0.05, ki 0.002, kd 0, λ peaked near 7 and fell back to 1.4 (300 k-step pilot:
# cost 11.5, return 418.8).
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
  cost_gamma: null
  cost_gae_lambda: null
  lagrangian_kp: 0.05
  lagrangian_ki: 0.002
  lagrangian_kd: 0.0
  initial_lagrange_multiplier: 0.0
  vec_env_wrapper: agents.training.StartupGate
  callback: agents.training.ZeroResidualInit
