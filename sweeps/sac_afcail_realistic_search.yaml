# A SAC search on the realistic task with the AFCAIL base (RRR3TrackAFCAILRealistic-v0): Optuna's
# TPE sampler proposes 3 configurations of SAC's learning rate, discount, target update and
# target entropy, and whether the policy sees a 4-step observation history; ASHA stops the
# weaker half at 20 k env steps, the rest train for 40 k. SAC makes 1 update per 4
# transitions (hyperparams/sac.yml), ~10x PPO's CPU per env step, so its budget here is a
# fifth of the PPO search's (what this 2-core machine allowed): a coarse filter on one
# seed, not a verdict. The metric is the EvalCallback's mean RMS position error over its
# 10 fixed episodes (seeds 500-509), and the kept model is the lowest-error one.
#   python scripts/sweep.py sweeps/sac_afcail_realistic_search.yaml
name: sac_afcail_realistic_search
storage_path: runs/sweeps
cpus_per_trial: 1
max_concurrent_trials: 1
metric: eval_rms_position_error_mm_mean
mode: min
args:
  algo: sac
  env_id: RRR3TrackAFCAILRealistic-v0
  total_timesteps: 40000
  eval_freq: 20000
  checkpoint_freq: 40000
  keep_metric: rms_position_error
  eval_episodes: 2
  held_out: []
  plots: false
  tensorboard: false
search:
  num_samples: 3
  seed: 0
  space:
    learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
    gamma: {uniform: [0.95, 0.995]}
    tau: {loguniform: [0.002, 0.02]}
    target_entropy: {uniform: [-4.5, -1.5]}
    history: {choice: [0, 4]}
  asha: {grace_period: 20000, reduction_factor: 2}
