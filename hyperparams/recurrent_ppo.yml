# RecurrentPPO (sb3-contrib: PPO with an LSTM policy) on the rrr3-gym tasks, in rl-zoo3's
# format (see ppo.yml). The settings of ppo.yml; the LSTM (64 units, one layer; actor and
# critic each their own) replaces the first hidden layer, so the policy can carry what it
# infers about the drawn robot from one agent step to the next. Its minibatches are whole
# sequences of each robot's rollout (n_steps = 256 agent steps, 2.56 s).
RRR3TrackAFCAIL-v0: &residual
  n_timesteps: !!float 1e6
  policy: MlpLstmPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 0.0003
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: {log_std_init: -1.5, lstm_hidden_size: 64, n_lstm_layers: 1,
                  enable_critic_lstm: true, net_arch: {pi: [64], vf: [64]}}
  vec_env_wrapper: agents.training.StartupGate
  callback: agents.training.ZeroResidualInit
RRR3TrackAFC-v0: *residual
RRR3TrackPID-v0: *residual
RRR3Track-v0:
  <<: *residual
  vec_env_wrapper: null
RRR3TrackAFCAILRealistic-v0: *residual
RRR3TrackAFCRealistic-v0: *residual
RRR3TrackPIDRealistic-v0: *residual
RRR3TrackRealistic-v0:
  <<: *residual
  vec_env_wrapper: null
