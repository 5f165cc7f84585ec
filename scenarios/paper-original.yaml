# The paper's own variant of its testbed (Fig. 3b): the road, robots, camera and episodes of
# scenarios/paper.yaml, trained as the paper trains. Every departure a run's report lists is
# measured against this scenario (marl-attn train paper-original). Units: metres, seconds,
# radians.
name: paper-original
description: >
  Irregular closed road with left and right curves and two passive E-pucks, after the
  paper's Fig. 3b, trained the paper's way.
seed: 0
track:
  control_points:
    - [0.0, 0.0]
    - [0.8, -0.05]
    - [1.5, 0.1]
    - [1.95, 0.5]
    - [1.9, 1.05]
    - [1.45, 1.25]
    - [1.05, 1.0]
    - [0.65, 0.95]
    - [0.35, 1.4]
    - [-0.2, 1.5]
    - [-0.6, 1.1]
    - [-0.55, 0.45]
  lane_width: 0.11
  line_width: 0.012
  centre_line: dashed
robot:
  # a different start each episode (seeded), so that evaluation episodes are different drives
  start: {arc_length: 0.0, lane: 0, jitter: {arc_length: 0.3, lateral: 0.01, heading: 0.1}}
  ir_noise: true
camera:
  width: 52
  height: 39
  fov: 0.84
  tilt: 0.36
  # rows 0-1 are the far regions (0.45 to 0.7 m ahead), the rest near (to 0.41 m): a robot at
  # the advisor's passing distance (0.45 m) shows in MN, LN, RN (measured in issue 5: at
  # row 9 the near regions see only 0.07-0.19 m and the ACL consults MF at nearly every step)
  near_far_row: 2
  renderer: analytic
obstacles:
  - {arc_length: 1.6, lane: 0}
  - {arc_length: 4.2, lane: 1}
physics:
  drive: kinematic
  time_step: 0.004166666666666667
  control_period: 0.2
# The paper's recipe: no excursions in phase 1, the LDEs imitate each on its own, phase 2
# under the max-expertness fusion, no advisor labels after phase 1, no calibration.
learner:
  vision: {k_max: 300, ensemble_boost: 0}
  ir: {k_max: 300, ensemble_boost: 0}
phases:
  phase1_episodes: 80
  phase2_min_episodes: 1
  phase2_max_episodes: 4
  phase3_episodes: 40
