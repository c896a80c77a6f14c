# Every base controller under the PPO residual (and PPO from scratch), 3 seeds each:
# 12 trials. Any train.Args field (e.g. `algo: [ppo, sac, td3]`, `env_id: [RRR3TrackPID-v0]`)
# or hyperparameter of the algorithm (e.g. `gamma: [0.95, 0.99]`) can be a grid axis.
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
