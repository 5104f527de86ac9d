# graspexp's experiment defaults (graspexp/config.py: ExperimentConfig). Override any key on the
# command line with --set KEY=VALUE, e.g. --set learn.successes=50 --set platform.ft.force_threshold_n=5
object: pan
seed: 0
workers: 1
platform: platform.yaml      # relative to this file
fsm: fsm.yaml

learn:                       # graspexp learn: explore the initial density
  successes: 20
  max_trials: 3000
evaluate:                    # graspexp evaluate: sample the empirical density
  successes: 20
  max_trials: 3000
best_achievable:             # graspexp evaluate --best-achievable (paper §5.2)
  trials: 20
  candidates: 50
discriminative:              # graspexp evaluate --discriminative (paper §4.5; discriminative.py)
  candidates: 10             # the best of 10 empirical samples by p(s | x)
  failures: [e_r]            # the failures p(s | x) learns from: e_r (executed grasps) or [e_r, e_p]

density:
  position_bandwidth_mm: 10.0     # paper §3.1: about 10 mm
  orientation_bandwidth_deg: 5.0  # and 5 degrees
  importance_c: null              # eq. 15; null: peak kernel value / number of kernels (§4.4)

planner:
  floor_drop_mm: 30          # the planner's floor lies this far below the foam surface (§5.1)
  max_checks: 50000          # collision checks one RRT-Connect query may make (~0.5 s here)
  simplify_checks: 5000      # and the simplification of its path (~0.05 s); no clock is read
  resolution: 0.002

perception:
  track: true                # after a push, refine the standing estimate first (vision/pose.py)

log:
  sample_period_s: 0.04      # joint, F/T, finger-gap and link-pose samples during motion
  images: false              # log the stereo pair of each pose estimate
