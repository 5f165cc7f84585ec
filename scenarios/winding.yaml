# A tight winding road: meanders, hairpins and chicanes turning both ways, every curve close
# to the tightest the checks allow (the inner lane's centre about 0.08 m from the centre of
# the curve, the robot's left/right actions turn on 0.069 m), and one static E-puck on the
# top straight to overtake. Units: metres, seconds, radians.
#
# The centre line was laid out as straights and circular arcs (0.16 m curves, 0.2 m
# hairpins, 0.25 m corners), sampled every 0.2 m and relaxed where the spline through the
# points came out tighter than 0.135 m. Neighbouring meander legs are 0.37 m apart, just
# over the 0.32 m two roads with their markers need (python -m marl_attn.scenario_io
# scenarios/winding.yaml checks it).
name: winding
description: >
  Tight winding road: meanders, hairpins and chicanes of both directions near the robot's
  turning limit, one static passive E-puck on the top straight.
seed: 0
track:
  control_points:
    # bottom, heading east: the start
    - [0.00, 0.00]
    - [0.31, 0.01]
    # a meander into the loop (left, right hairpin, left)
    - [0.44, 0.07]
    - [0.50, 0.17]
    - [0.51, 0.31]
    - [0.61, 0.48]
    - [0.81, 0.48]
    - [0.91, 0.31]
    - [0.91, 0.16]
    - [0.96, 0.05]
    # a second, shorter meander
    - [1.07, 0.00]
    - [1.12, 0.00]
    - [1.23, 0.05]
    - [1.28, 0.16]
    - [1.28, 0.21]
    - [1.38, 0.38]
    - [1.58, 0.38]
    - [1.68, 0.21]
    - [1.68, 0.16]
    - [1.73, 0.05]
    # the first corner (left)
    - [1.84, 0.00]
    - [2.14, 0.00]
    - [2.32, 0.07]
    - [2.39, 0.25]
    # the right side, heading north: a bump out to the right
    - [2.39, 0.43]
    - [2.41, 0.52]
    - [2.45, 0.59]
    - [2.48, 0.70]
    - [2.45, 0.80]
    - [2.41, 0.87]
    # ... and a bump into the loop to the left
    - [2.39, 0.95]
    - [2.39, 1.08]
    - [2.35, 1.18]
    - [2.28, 1.25]
    - [2.23, 1.39]
    - [2.28, 1.53]
    - [2.35, 1.60]
    - [2.39, 1.71]
    # the second corner
    - [2.39, 1.89]
    - [2.32, 2.07]
    - [2.14, 2.14]
    # top, heading west: a meander out of the loop (right, left hairpin, right)
    - [1.89, 2.14]
    - [1.78, 2.19]
    - [1.73, 2.30]
    - [1.73, 2.40]
    - [1.63, 2.57]
    - [1.43, 2.57]
    - [1.33, 2.40]
    - [1.32, 2.30]
    - [1.26, 2.21]
    - [1.13, 2.15]
    # the top straight (the static obstacle stands here)
    - [0.78, 2.14]
    - [0.39, 2.14]
    # the third corner
    - [0.00, 2.14]
    - [-0.18, 2.07]
    - [-0.25, 1.89]
    # the left side, heading south: a bump into the loop
    - [-0.25, 1.67]
    - [-0.23, 1.58]
    - [-0.20, 1.51]
    - [-0.18, 1.42]
    - [-0.20, 1.32]
    - [-0.23, 1.25]
    - [-0.25, 1.13]
    # the last straight and corner back to the start
    - [-0.25, 0.72]
    - [-0.25, 0.25]
    - [-0.18, 0.07]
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
  - {arc_length: 7.95, lane: 0}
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
# The full observer at its own best: trained in a run of its own (phase 1 only, the LDEs
# there inert) without the excursions. Seed 0, 20 episodes: 12 of 20 failed at -0.206 a step;
# with the recipe above (each excursion ends its phase-1 episode off the road: 15 thousand
# motor steps of phase 1 against 119 thousand) 20 of 20 failed at -1.328.
baselines:
  full_observer:
    name: phase 1 without excursions
    set:
      phases.advisor_excursions.probability: 0
