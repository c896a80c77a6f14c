# Seeds 1 and 2 of the best configuration of sweeps/sac_afc_realistic_search.yaml (its trial
# 62a7acee: the lowest EvalCallback RMS error at 40 k steps, seed 0, the search's budget)
# on the realistic AFC base, two at a time: three seeds in all with the search's own
# trial, what this 2-core machine allowed (SAC costs ~10x PPO's CPU per env step). Every
# trial has the search trial's arguments but its seed; the leaderboard groups the runs
# that differ only in their seed.
#   python scripts/sweep.py sweeps/sac_afc_realistic_best_seeds.yaml
name: sac_afc_realistic_best_seeds
storage_path: runs/sweeps
cpus_per_trial: 1
max_concurrent_trials: 2
metric: eval_rms_position_error_mm_mean
mode: min
args:
  algo: sac
  env_id: RRR3TrackAFCRealistic-v0
  total_timesteps: 40000
  eval_freq: 20000
  checkpoint_freq: 40000
  keep_metric: rms_position_error
  eval_episodes: 2
  held_out: []
  plots: false
  tensorboard: false
  history: 4
  learning_rate: 0.00035384535909065536
  gamma: 0.9821835214867589
  tau: 0.008012967323928791
  target_entropy: -2.8653504510093093
trials:
  - {seed: 1}
  - {seed: 2}
