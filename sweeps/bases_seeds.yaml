# Every base controller under the PPO residual (and PPO from scratch), 3 seeds each:
# 12 trials. Any train.Args field can be a grid axis or a list entry: once train.py has
# --algo and --env-id, add e.g. `algo: [ppo, sac, td3]` or `env_id: [RRR3TrackAFCAIL-v0]`.
#   python scripts/sweep.py sweeps/bases_seeds.yaml
name: bases_seeds
storage_path: runs/sweeps
cpus_per_trial: 1
metric: rms_position_error_mm
mode: min
args:
  total_timesteps: 500000
grid:
  base: [afcail, afc, pid, none]
  seed: [0, 1, 2]
