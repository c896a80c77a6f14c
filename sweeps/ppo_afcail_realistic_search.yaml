# A search on the realistic task with the AFCAIL base (RRR3TrackAFCAILRealistic-v0): Optuna's
# TPE sampler proposes 6 PPO configurations, among them whether the policy sees an
# observation history and whether its critic sees the drawn robot (train.Args fields beside
# PPO's hyperparameters); ASHA stops the weaker half at 50 k and 100 k env steps, the rest
# train for 200 k (the budget this machine allowed). One trial at a time (the machine has 2 shared cores), seed 0 for all:
# the search ranks configurations on one seed each, so it is a coarse filter, not a
# verdict. The metric is the EvalCallback's mean RMS position error over its 10 fixed
# episodes (seeds 500-509), never the leaderboard's (1000-1009); each trial's final
# comparison is cut to 2 episodes of the paper's scenario (it does not rank anything).
#   python scripts/sweep.py sweeps/ppo_afcail_realistic_search.yaml
name: ppo_afcail_realistic_search
storage_path: runs/sweeps
cpus_per_trial: 1
max_concurrent_trials: 1
metric: eval_rms_position_error_mm_mean
mode: min
args:
  env_id: RRR3TrackAFCAILRealistic-v0
  total_timesteps: 200000
  eval_freq: 50000
  checkpoint_freq: 100000
  keep_metric: rms_position_error
  eval_episodes: 2
  held_out: []
  plots: false
  tensorboard: false
search:
  num_samples: 6
  seed: 0
  space:
    learning_rate: {loguniform: [3.0e-5, 1.0e-3]}
    n_epochs: {randint: [3, 11]}          # 3 .. 10
    clip_range: {uniform: [0.1, 0.3]}
    gamma: {uniform: [0.95, 0.995]}
    history: {choice: [0, 4, 8]}
    privileged_critic: {choice: [false, true]}
  asha: {grace_period: 50000, reduction_factor: 2}
