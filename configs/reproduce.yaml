# graspexp reproduce: the paper's whole experiment (§5.2) with the quotas of its Figure 15.
# Each object: learn (initial density) until `initial_successes` successes, evaluate (samples of
# the empirical density) until `empirical_successes`, then `best_achievable_trials` counted
# best-achievable trials (s + e_r + e_p). `overrides` are --set KEY=VALUE for experiment.yaml.
experiment: experiment.yaml    # relative to this file
objects: [pan, knife, basket]
seed: 0
workers: 2
teacher_grasps: 300            # reproduce --initial teacher: the teacher's antipodal grasps per object

profiles:
  full:                        # Figure 15
    quotas:
      pan:    {initial_successes: 200, empirical_successes: 100, best_achievable_trials: 138}
      knife:  {initial_successes: 100, empirical_successes: 100, best_achievable_trials: 223}
      basket: {initial_successes: 151, empirical_successes: 100, best_achievable_trials: 112}
    # A user's object (--objects path/to/mug.yaml), which `quotas` does not name.
    default_quotas: {initial_successes: 100, empirical_successes: 100, best_achievable_trials: 100}
    # Caps far above the trials the quotas take (about 17,000 for the pan's initial row at
    # its ~1.2% success per trial), so that every quota is met.
    overrides: [learn.max_trials=40000, evaluate.max_trials=8000]
  quick:                       # graspexp reproduce --quick: the pipeline end to end, for CI
    quotas:
      pan:    {initial_successes: 3, empirical_successes: 2, best_achievable_trials: 3}
      knife:  {initial_successes: 3, empirical_successes: 2, best_achievable_trials: 3}
      basket: {initial_successes: 3, empirical_successes: 2, best_achievable_trials: 3}
    default_quotas: {initial_successes: 3, empirical_successes: 2, best_achievable_trials: 3}
    overrides: [learn.max_trials=300, evaluate.max_trials=300]
