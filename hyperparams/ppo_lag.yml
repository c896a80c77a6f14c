# PPO-Lagrangian (agents/ppo_lagrangian.py, on stable-baselines3's PPO) on the rrr3-gym
# tasks, in rl-zoo3's format. Read by `python train.py --algo ppo_lag --cost-limit C`; the
# budget C is train.py's --cost-limit, never an entry here. rl-zoo3 has no ppo_lag.
# One entry, `default`, for every task: PPO's residual entry (hyperparams/ppo.yml) and the
# constrained method's own keys:
#   cost_gamma, cost_gae_lambda   discount and GAE lambda of the costs' advantages and of
#                                 the cost critic's targets (null: gamma / gae_lambda)
#   lagrangian_kp, _ki, _kd       PID gains of the Lagrange multiplier, per unit of episode
#                                 cost (Stooke et al. 2020; kp = kd = 0: plain dual ascent,
#                                 step ki); the values are OmniSafe's PID-Lagrangian defaults
#   initial_lagrange_multiplier   the multiplier before the first update (the PID's integral
#                                 starts there)
default: &default
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 0.0003
  n_steps: 256          # per robot: 500-step episodes end in every second rollout (the others
                        # estimate the episode cost: agents/ppo_lagrangian.py)
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5          # also the cost critic's loss weight
  max_grad_norm: 0.5    # the cost critic's gradient is clipped to it on its own
  policy_kwargs: {log_std_init: -1.5, net_arch: {pi: [64, 64], vf: [64, 64]}}
  cost_gamma: null
  cost_gae_lambda: null
  lagrangian_kp: 0.1
  lagrangian_ki: 0.01
  lagrangian_kd: 0.01
  initial_lagrange_multiplier: 0.0
  vec_env_wrapper: agents.training.StartupGate
  callback: agents.training.ZeroResidualInit
# the realistic safe task (rrr3_gym.SAFE_TASKS: the realistic AFCAIL task plus constraints):
# the PPO values tuned on its unconstrained sibling (hyperparams/ppo.yml,
# RRR3TrackAFCAILRealistic-v0: learning_rate, n_epochs, clip_range, gamma)
RRR3TrackAFCAILSafeRealistic-v0:
  <<: *default
  learning_rate: 0.00020554062603827
  n_epochs: 8
  clip_range: 0.22055267521432875
  gamma: 0.9745197432348603
