# TD3 (stable-baselines3) on the rrr3-gym tasks, in rl-zoo3's format (see ppo.yml).
# Residual of 10 Nm per action unit: exploration noise N(0, 0.1) per unit = 1 Nm per joint;
# the target policy smoothing noise 0.1 unit (clipped at 0.25 unit = 2.5 Nm). The actor's
# last layer (and its target copy) is zeroed (ZeroResidualInit): training starts at the
# base controller.
RRR3TrackAFCAIL-v0: &residual
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 0.0003
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 2
  noise_type: normal
  noise_std: 0.1
  target_policy_noise: 0.1
  target_noise_clip: 0.25
  policy_kwargs: {net_arch: [256, 256]}
  vec_env_wrapper: agents.training.StartupGate
  callback: agents.training.ZeroResidualInit
RRR3TrackAFC-v0: *residual
RRR3TrackPID-v0: *residual
RRR3Track-v0:
  <<: *residual
  vec_env_wrapper: null
# realistic tasks (rrr3_gym.REALISTIC_TASKS: realism="realistic", randomize=True): the same
# settings as their ideal ids
RRR3TrackAFCAILRealistic-v0: *residual
RRR3TrackAFCRealistic-v0: *residual
RRR3TrackPIDRealistic-v0: *residual
RRR3TrackRealistic-v0:
  <<: *residual
  vec_env_wrapper: null
