# Seeds 0-9 of the best configuration of sweeps/ppo_afcail_realistic_search.yaml (its trial
# 467d035a: the lowest EvalCallback RMS error at 200 k steps, seed 0, and still falling
# there) on the realistic AFCAIL base, each trained for 400 k env steps (twice the
# search's budget: its curve had not levelled off), two at a time. Every trial has the
# search trial's arguments but its seed and budget; the leaderboard groups the runs that
# differ only in their seed.
#   python scripts/sweep.py sweeps/ppo_afcail_realistic_best_seeds.yaml
name: ppo_afcail_realistic_best_seeds
storage_path: runs/sweeps
cpus_per_trial: 1
max_concurrent_trials: 2
metric: eval_rms_position_error_mm_mean
mode: min
args:
  env_id: RRR3TrackAFCAILRealistic-v0
  total_timesteps: 400000
  eval_freq: 50000
  checkpoint_freq: 100000
  keep_metric: rms_position_error
  eval_episodes: 2
  held_out: []
  plots: false
  tensorboard: false
  history: 4
  privileged_critic: true
  learning_rate: 0.00020554062603827
  n_epochs: 8
  clip_range: 0.22055267521432875
  gamma: 0.9745197432348603
trials:
  - {seed: 0}
  - {seed: 1}
  - {seed: 2}
  - {seed: 3}
  - {seed: 4}
  - {seed: 5}
  - {seed: 6}
  - {seed: 7}
  - {seed: 8}
  - {seed: 9}
