# SAC (stable-baselines3) on the rrr3-gym tasks, in rl-zoo3's format (see ppo.yml).
# Residual of 10 Nm per action unit (the env's residual_scale): exploration is set in
# action units, so 0.1 unit = 1 Nm.
#  - the actor's mean layer is zeroed (callback ZeroResidualInit; train.py --zero-init):
#    the deterministic residual starts at exactly 0, i.e. at the base controller; its
#    log-std layer starts at log_std_init = -1.5 (std 0.22 units, 2.2 Nm, as PPO's).
#  - target_entropy -2.65 = 3 * (0.5 ln(2 pi e) + ln 0.1): the entropy of a Gaussian of std
#    0.1 unit (1 Nm) per joint (tanh's correction is negligible near a zero mean); SB3's
#    default -dim(A) = -3 is std 0.09. ent_coef starts at 0.1 (learned: "auto").
#  - learning_starts: the first 5000 steps act uniformly at random in [-1, 1] (SB3's
#    warm-up), 10 episodes of data before the first update.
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
  train_freq: 1         # one vector step = 8 transitions
  gradient_steps: 2     # per vector step: 1 update per 4 transitions
  ent_coef: auto_0.1
  target_entropy: -2.65
  policy_kwargs: {log_std_init: -1.5, net_arch: [256, 256]}
  vec_env_wrapper: agents.training.StartupGate
  callback: agents.training.ZeroResidualInit
RRR3TrackAFC-v0: *residual
RRR3TrackPID-v0: *residual
RRR3Track-v0:
  <<: *residual
  vec_env_wrapper: null
# realistic tasks (rrr3_gym.REALISTIC_TASKS: realism="realistic", randomize=True): the same
# settings as their ideal ids, but the AFC and AFCAIL bases': tuned there
# the best trial of sweeps/sac_afc_realistic_search.yaml (Optuna + ASHA, 3 trials, 40 k env
# steps, seed 0; sweeps/sac_afc_realistic_search/): its learning_rate, gamma, tau and
# target_entropy. That trial also trained with train.py --history 4 (a train.py field,
# not a SAC argument) and --keep-metric rms_position_error.
RRR3TrackAFCRealistic-v0: &realistic_tuned
  <<: *residual
  learning_rate: 0.00035384535909065536
  gamma: 0.9821835214867589   # horizon ~ 56 agent steps = 0.56 s
  tau: 0.008012967323928791
  target_entropy: -2.8653504510093093
# the best trial of sweeps/sac_afcail_realistic_search.yaml (the same 3 configurations on the
# AFCAIL base; sweeps/sac_afcail_realistic_search/): the same values, and the same train.py
# fields. Its error fell below AFCAIL's by 20 k steps and rose again by 40 k, so keep the
# EvalCallback's best model (--keep-metric rms_position_error), not the last.
RRR3TrackAFCAILRealistic-v0: *realistic_tuned
RRR3TrackPIDRealistic-v0: *residual
RRR3TrackRealistic-v0:
  <<: *residual
  vec_env_wrapper: null
