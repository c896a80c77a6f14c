# A hyperparameter search: Optuna's TPE sampler proposes 16 PPO configurations (the keys of
# space are PPO's hyperparameters, entries of hyperparams/ppo.yml: the sampled values
# override the file's), ASHA stops the weaker half at 25 k, 50 k and 100 k env steps
# (grace_period x reduction_factor^k); the rest train for the full 200 k. The metric must be one reported at every evaluation.
#   python scripts/sweep.py sweeps/ppo_search.yaml
name: ppo_search
storage_path: runs/sweeps
cpus_per_trial: 1
metric: eval_reward_mean
mode: max
args:
  total_timesteps: 200000
  eval_freq: 25000
  checkpoint_freq: 50000
search:
  num_samples: 16
  seed: 0                     # the sampler's seed
  space:
    learning_rate: {loguniform: [1.0e-5, 1.0e-3]}
    n_epochs: {randint: [3, 21]}          # 3 .. 20
    gamma: {uniform: [0.95, 0.999]}
    clip_range: {uniform: [0.1, 0.3]}
    gae_lambda: {uniform: [0.9, 0.99]}
  asha: {grace_period: 25000, reduction_factor: 2}
