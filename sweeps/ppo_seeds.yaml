# 8 PPO seeds of the residual policy on AFCAIL, 200 k env steps each (train.py's defaults
# and hyperparams/ppo.yml otherwise): the sweep scripts/sweep_benchmark.py measures
# against 8 runs in a row.
#   python scripts/sweep.py sweeps/ppo_seeds.yaml
name: ppo_seeds
storage_path: runs/sweeps     # a shared folder or a bucket URI on a cluster (--storage-path)
cpus_per_trial: 1             # = the trial's torch and numba threads
max_failures: 2               # retries of a trial whose worker died, from its last checkpoint
metric: rms_position_error_mm # ranks the summary table
mode: min
args:                         # train.Args fields (and hyperparameters) of every trial
  total_timesteps: 200000     # (evaluated, and checkpointed for the sweep, every 50 k)
grid:
  seed: [0, 1, 2, 3, 4, 5, 6, 7]
