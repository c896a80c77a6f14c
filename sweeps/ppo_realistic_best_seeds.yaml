# Seeds of the best configuration of sweeps/ppo_afc_realistic_search.yaml (its trial
# 1011c3ab: the lowest EvalCallback RMS error at 200 k steps, seed 0) on both realistic
# bases: seeds 1-9 on AFC (seed 0 is the search's own trial, the same arguments) and seeds
# 0-9 on AFCAIL (the AFC base's tuned values, not tuned there), in alternation, one at a
# time, so that a stop leaves both bases with seeds. Every trial has the search trial's
# arguments but its seed and task; the leaderboard groups the runs that differ only in
# their seed.
#   python scripts/sweep.py sweeps/ppo_realistic_best_seeds.yaml
name: ppo_realistic_best_seeds
storage_path: runs/sweeps
cpus_per_trial: 1
max_concurrent_trials: 1
metric: eval_rms_position_error_mm_mean
mode: min
args:
  total_timesteps: 200000
  eval_freq: 50000
  checkpoint_freq: 100000
  keep_metric: rms_position_error
  eval_episodes: 2
  held_out: []
  plots: false
  tensorboard: false
  history: 0
  privileged_critic: true
  learning_rate: 0.0008236400756555738
  n_epochs: 7
  clip_range: 0.1829323879981047
  gamma: 0.9619050025447082
trials:
  - {env_id: RRR3TrackAFCRealistic-v0, seed: 1}
  - {env_id: RRR3TrackAFCAILRealistic-v0, seed: 0}
  - {env_id: RRR3TrackAFCRealistic-v0, seed: 2}
  - {env_id: RRR3TrackAFCAILRealistic-v0, seed: 1}
  - {env_id: RRR3TrackAFCRealistic-v0, seed: 3}
  - {env_id: RRR3TrackAFCAILRealistic-v0, seed: 2}
  - {env_id: RRR3TrackAFCRealistic-v0, seed: 4}
  - {env_id: RRR3TrackAFCAILRealistic-v0, seed: 3}
  - {env_id: RRR3TrackAFCRealistic-v0, seed: 5}
  - {env_id: RRR3TrackAFCAILRealistic-v0, seed: 4}
  - {env_id: RRR3TrackAFCRealistic-v0, seed: 6}
  - {env_id: RRR3TrackAFCAILRealistic-v0, seed: 5}
  - {env_id: RRR3TrackAFCRealistic-v0, seed: 7}
  - {env_id: RRR3TrackAFCAILRealistic-v0, seed: 6}
  - {env_id: RRR3TrackAFCRealistic-v0, seed: 8}
  - {env_id: RRR3TrackAFCAILRealistic-v0, seed: 7}
  - {env_id: RRR3TrackAFCRealistic-v0, seed: 9}
  - {env_id: RRR3TrackAFCAILRealistic-v0, seed: 8}
  - {env_id: RRR3TrackAFCAILRealistic-v0, seed: 9}
