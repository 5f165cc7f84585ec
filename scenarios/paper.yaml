# The paper's testbed (Fig. 3b): an irregular closed two-lane road with curves of both
# directions and two other E-pucks wearing red bounding boxes. Units: metres, seconds, radians.
name: paper
description: >
  Irregular closed road with left and right curves and two passive E-pucks, after the
  paper's Fig. 3b.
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
  # beside single random actions (advisor_noise 0.2), a wrong action held for 3 to 8 steps
  # starts at 3% of phase 1's steps: the learners see the road's edge and robots close ahead
  # and the advisor's way back (the seven-LDE product's collisions fell to 0 on 4 seeds of 5)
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
# there inert: nothing reads them while the advisor drives) without the excursions, which
# leave it off the road. Seed 0, 20 episodes: 0 of 20 failed at -0.089 a step, as with the
# paper's way and a phase 2 (-0.089, 0 of 20), at a fraction of its cost (80 s of one core);
# with the recipe above it failed in 20 of 20 (-0.446). The report shows both.
baselines:
  full_observer:
    name: phase 1 without excursions
    set:
      phases.advisor_excursions.probability: 0
