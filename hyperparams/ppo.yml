# PPO (stable-baselines3) on the rrr3-gym tasks, in rl-zoo3's format: one entry per
# registered env id (rrr3_gym.TASKS). Read by `python train.py --algo ppo` and by rl-zoo3:
#   python -m rl_zoo3.train --algo ppo --env RRR3TrackAFCAIL-v0 --gym-packages rrr3_gym \
#       --conf-file hyperparams/ppo.yml
# The residual entry is the shipped run's (agents/pretrained: `python train.py`).
# `vec_env_wrapper` and `callback` give rl-zoo3 the start-up gate and the zero-initialized
# residual; train.py applies both itself (its --startup-gate and --zero-init fields).
RRR3TrackAFCAIL-v0: &residual
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 0.0003
  n_steps: 256          # per robot: a rollout is 2048 transitions
  batch_size: 256
  n_epochs: 10
  gamma: 0.99           # horizon ~ 1 / (1 - gamma) = 100 agent steps = 1 s
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  # log_std_init -1.5: std 0.22 action units, 2.2 Nm of exploration at 10 Nm per unit
  policy_kwargs: {log_std_init: -1.5, net_arch: {pi: [64, 64], vf: [64, 64]}}
  vec_env_wrapper: agents.training.StartupGate
  callback: agents.training.ZeroResidualInit
RRR3TrackAFC-v0: *residual
RRR3TrackPID-v0: *residual
# torque action (PPO from scratch, the ablation): the same, without the start-up gate
RRR3Track-v0:
  <<: *residual
  vec_env_wrapper: null
# realistic tasks (rrr3_gym.REALISTIC_TASKS: realism="realistic", randomize=True): the same
# settings as their ideal ids, but the AFC and AFCAIL bases': tuned there
# the best trial of sweeps/ppo_afcail_realistic_search.yaml (Optuna + ASHA, 6 trials, 200 k
# env steps, seed 0; sweeps/ppo_afcail_realistic_search/): its learning_rate, n_epochs,
# clip_range and gamma. That trial also trained with train.py --history 4
# --privileged-critic (train.py fields, not PPO arguments) and --keep-metric
# rms_position_error.
RRR3TrackAFCAILRealistic-v0:
  <<: *residual
  learning_rate: 0.00020554062603827
  n_epochs: 8
  clip_range: 0.22055267521432875
  gamma: 0.9745197432348603   # horizon ~ 39 agent steps = 0.39 s
# the best trial of sweeps/ppo_afc_realistic_search.yaml (Optuna + ASHA, 6 trials, 200 k env
# steps, seed 0; sweeps/ppo_afc_realistic_search/): its learning_rate, n_epochs,
# clip_range and gamma. That trial also trained with train.py --privileged-critic (a
# train.py field, not a PPO argument) and --keep-metric rms_position_error.
RRR3TrackAFCRealistic-v0:
  <<: *residual
  learning_rate: 0.0008236400756555738
  n_epochs: 7
  clip_range: 0.1829323879981047
  gamma: 0.9619050025447082   # horizon ~ 26 agent steps = 0.26 s
RRR3TrackPIDRealistic-v0: *residual
RRR3TrackRealistic-v0:
  <<: *residual
  vec_env_wrapper: null
