# A longer, gently curving road (12.5 m) crowded with five passive E-pucks moving along
# their lanes: three slow ones on the right lane and two faster ones on the left (the
# overtaking) lane, so the robot meets traffic in both lanes. Units: metres, seconds, radians.
#
# Obstacles do not interact with each other (world/obstacles.py), so the ones that share a
# lane share a speed and keep their gaps; the lanes differ. The robot's "fast" action is
# 6.28 rad/s x 0.02 m = 0.126 m/s, "medium" 0.084 m/s: it can overtake both lanes' traffic.
name: crowded
description: >
  Longer road with gentle curves of both directions and five moving passive E-pucks, three
  slow ones in the right lane and two faster ones in the left lane.
seed: 0
track:
  control_points:
    # bottom, heading east: the start and a long straight
    - [0.00, 0.00]
    - [0.70, 0.00]
    - [1.31, 0.00]
    # a gentle bump into the loop
    - [1.50, 0.02]
    - [1.62, 0.06]
    - [1.80, 0.09]
    - [1.98, 0.06]
    - [2.10, 0.02]
    - [2.25, 0.00]
    # the first corner (left)
    - [2.65, 0.00]
    - [3.10, 0.00]
    - [3.42, 0.13]
    - [3.55, 0.45]
    # the right side, heading north: a bump out of the loop
    - [3.55, 0.73]
    - [3.58, 0.88]
    - [3.65, 1.03]
    - [3.71, 1.26]
    - [3.65, 1.50]
    - [3.58, 1.64]
    - [3.55, 1.80]
    - [3.55, 2.08]
    # the second corner
    - [3.42, 2.40]
    - [3.10, 2.53]
    # top, heading west: a bump out of the loop (right, left, right)
    - [2.70, 2.53]
    - [2.53, 2.59]
    - [2.40, 2.70]
    - [2.09, 2.83]
    - [1.79, 2.70]
    - [1.66, 2.59]
    - [1.49, 2.53]
    # the top straight
    - [1.09, 2.53]
    - [0.54, 2.53]
    # the third corner
    - [0.00, 2.53]
    - [-0.32, 2.40]
    - [-0.45, 2.08]
    # the left side, heading south: a bump into the loop
    - [-0.45, 1.81]
    - [-0.43, 1.68]
    - [-0.39, 1.56]
    - [-0.36, 1.38]
    - [-0.39, 1.19]
    - [-0.43, 1.08]
    - [-0.45, 0.91]
    # the last corner back to the start
    - [-0.45, 0.45]
    - [-0.29, 0.16]
  lane_width: 0.11
  line_width: 0.012
  centre_line: dashed
robot:
  # a different start each episode (seeded), so that evaluation episodes are different drives
  start: {arc_length: 0.0, lane: 0, jitter: {arc_length: 0.3, lateral: 0.01, heading: 0.1}}
  ir_noise: true
camera:
  # the recipe's near/far boundary (see paper.yaml): the near regions see to 0.41 m
  near_far_row: 2
obstacles:
  # the right lane: slow traffic, 0.03 m/s
  - {arc_length: 1.2, lane: 0, speed: 0.03}
  - {arc_length: 5.2, lane: 0, speed: 0.03}
  - {arc_length: 9.0, lane: 0, speed: 0.03}
  # the left lane: faster traffic, 0.06 m/s
  - {arc_length: 3.0, lane: 1, speed: 0.06}
  - {arc_length: 7.4, lane: 1, speed: 0.06}
physics:
  drive: kinematic
  time_step: 0.004166666666666667
  control_period: 0.2
# This project's recipe (measured in issue 5; every run's report lists these departures from
# the paper). The paper's own variant: --set phases.advisor_labels=[]
# --set phases.phase2_min_episodes=1 --set phases.phase2_max_episodes=4
# --set phases.phase3_calibration_episodes=0 --set learner.vision.ensemble_boost=0
# --set learner.ir.ensemble_boost=0 --set phases.advisor_excursions.probability=0
learner:
  # larger partitions for the LDEs (120 components by default): with 40 phase-1 episodes the
  # seven-LDE product drives as well as the full observer. Each lesson half product-aware
  # (weighed by how wrong the product of all seven was), half plain imitation: each LDE's
  # belief then means something on its own (MN's argmax agrees with the seven-LDE product
  # 85% of the time, 14% with fully product-aware lessons), and the ACL stops earlier
  vision: {k_max: 300, ensemble_boost: 0.5}
  ir: {k_max: 300, ensemble_boost: 0.5}
phases:
  phase1_episodes: 80
  # beside single random actions, a wrong action held for 3 to 8 steps (see paper.yaml)
  advisor_excursions: {probability: 0.03, min_steps: 3, max_steps: 8}
  # no phase 2: the max-expertness fusion drives off the road within steps, and its TD
  # learning was measured to erode the seven-LDE product (2.85 -> 1.55 laps)
  phase2_min_episodes: 0
  phase2_max_episodes: 0
  # phase 3 trains the task and the attention concurrently: the LDEs keep learning (the
  # paper's way), from the advisor's labels of the states the ACL drives into (DAgger)
  advisor_labels: [3]
  phase3_episodes: 40
  # then 20 episodes calibrate the ACL on the LDEs it is evaluated with: the LDEs no longer
  # learn, the ACL learns from each episode after it ends and its values forget slower
  # (learned online, every label was imitated at once and the next step's beliefs already
  # said the advisor's action: phase 3 drove far better than the frozen policies could)
  phase3_calibration_episodes: 20
# No recipe of its own for the full observer (baselines): trained without the excursions
# (phase 1 only) it failed in 20 of 20 episodes of seed 0 (-0.360 a step, 19 collisions),
# with the recipe above also in 20 of 20 (-0.329): the scenario's recipe trains it.
