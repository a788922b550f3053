# Quadrotor variant of target-detection.yaml: every vehicle is the Chapter 3 flyable quadrotor
# (Section 3.4 vehicle, 6 kg nominal; true mass and inertias within +-20 % of nominal, seeded
# per vehicle), its Theorem 3.3.1 attitude/altitude controller at 200 Hz under the PWM^2
# amplitude and rate limits (p2 in [0, 1], |dp2/dt| <= 10/s), and the position loop tracking
# its own team reference (position, velocity, acceleration; yaw 0) (agents/vehicle_kinds.py).
# A 2-D team flown at a fixed 10 m altitude: Chapter 10 is planar (§10.3: "motion restricted
# to the horizontal plane"), the altitude channel holds the common height, and a 3-D team
# would only add vertical spreading of the cloud that the scenario does not ask for.
# The references are limited to what the vehicle can do (EXTENSION, spec §1.6): the position
# loop commands at most tilt_max = 25 deg, i.e. g tan(25 deg) = 4.6 m/s^2 of horizontal
# acceleration (less with the +20 % mass at the same thrust margin, which is ample: 800 N
# vs 71 N at hover); accel_max = 3 m/s^2 leaves a third of it for the loop's corrections.
# inertia_scale 0.1 (Ix = Iy = 0.5, Iz = 0.1 kg m^2): the Section 3.4 inertias (5 kg m^2 for
# a 6 kg vehicle with 0.25 m arms) hover at 7 % of p2_max, so p2 >= 0 leaves at most 7.4 N m
# of roll torque, 1.5 rad/s^2: too sluggish to follow the references' turns (measured: 0.84
# m tracking RMS, actual vehicles within 1 cm of each other, thousands of limited steps).
# The 0.1 scale is still a heavy airframe (a 6 kg quadrotor is typically 0.1-0.3 kg m^2).
# position_omega 2 rad/s (position loop kp = 4, kv = 4; default 1.2).
# Seed robustness (issue 14, benchmarks/seed_robustness.py): with the references' 1 m spacing,
# a 3 m initial spread and the pair spacing lowered over 2 s, only 9 of seeds 1-40 kept 0.5 m.
# The vehicles track with about 0.12 m RMS but lag up to 0.5-0.8 m in the cloud's manoeuvres
# (the lag is the inner loop's 8 rad/s attitude reference, whatever the inertia, p2 rate bound
# or position gains), while the reference separations fell to 0.59-0.66 m (0.33 m at seed 5,
# during the start from the 3 m spread).  What the physics needs, in the mission:
# * a wider team: beta = 2.41 (zero-force spacing (2.41/0.5)^(1/6) = 1.3 m), so that two
#   vehicles lagging 0.3 m each still keep 0.5 m; the investigators keep the 0.71 m pair
#   spacing that lets both be within 0.5 m of the target (pair_beta_scale 0.0259 = 0.125/1.3^6);
# * a gentler transit: the pair blends to the target over 14 s, not 8 s (the quintic blend's
#   own peak speed over the ~20 m is 1.875 x 20 / T: 2.7 m/s instead of 4.7 m/s), and closes
#   its spacing over 8 s instead of 2 s, i.e. on the way rather than inside the cloud;
# * the team placed within 1.5 m of its first desired point (team.initial, 3 m by default).
# Measured after: seeds 1-15, 11 pass (before: 6); what remained was the vehicles lagging
# references that turned sharply (the start, obstacle passes).  The references now also get the
# anticipatory terms of target-detection-pointmass.yaml (closing damping 8 1/s within 2 m,
# obstacle damping 4 1/s within 3 m), so they part and turn early and gently: seeds 1-40 all
# pass (min separation >= 0.63 m, obstacle clearance >= 0.87 m, tracking RMS about 0.06 m).
# Section 10.3.3, Figures 10.5-10.6 (see target-detection.yaml for the scenario).
name: target-detection-quadrotor
description: detect a target at 20 m, send the two closest, regroup (Sec. 10.3.3), quadrotors at 10 m
duration_s: 45
dt_ref: 0.01
seed: 7
observer: 1
reference: {accel_max: 3.0, speed_max: 5.0, beta: 2.41, closing_damping: 8.0, r_damping: 2.0,
            obstacle_damping: 4.0, r_obstacle_damping: 3.0}
team:
  kind: quadrotor
  perturbation: 0.2
  initial: {spread_radius: 1.5, min_spacing: 1.0}
  options: {altitude: 10.0, inertia_scale: 0.1, position_omega: 2.0}
  vehicles:
    - {id: 1, role: master}
    - {id: 2}
    - {id: 3}
    - {id: 4}
decision_making: {mode: centralized, master: 1}
obstacles: [[2.5, -4], [7, -17], [12, 3], [17, 9], [22, -3]]
targets:
  - {position: [8, -27], detection_radius: 20, identification_radius: 0.5, investigators: 2}
trajectories:
  survey: {type: sinusoid, origin: [0, 0], velocity: [1, 0], amplitude: [0, 8], period: 20,
           phase: 3.141592653589793}
tasks:
  - number: 1
    name: survey
    actions: [{vehicles: all, trajectory: survey}]
  - number: 2
    name: investigate
    actions:
      - {vehicles: payload, trajectory: payload, blend_s: 14, pair_beta_scale: 0.0259, ramp_s: 8}
  - number: 3
    name: regroup
    actions:
      - {vehicles: payload, trajectory: "task:1", blend_s: 10, pair_beta_scale: 1.0, ramp_s: 2}
# Decisions stamped ahead (lead_s: auto, docs/reliable-delivery.md), as in target-detection:
# over seeds 1-40 (benchmarks/seed_robustness.py) the mission's own link still passes 40, and
# with a lossy link every receiver no longer replays a decision stamped when it was issued:
# 20 % loss / 1 s passes 36 instead of 24 (6 -> 0 collisions), 40 % / 2 s collides at 1
# instead of 28 (it then fails only bandwidth_saving >= 100 and, at 10, the final offset).
rules:
  - {on: target_detected, task: 2, select: 2, lead_s: auto}
  - {on: target_reached, task: 3, lead_s: auto}
link:
  delay_s: 0.5
criteria:
  tracking_rms_m: "<= 0.3"
  saturation_violations: "== 0"
  targets_identified: "== 1"
  min_separation_m: ">= 0.5"
  collisions: "== 0"
  min_obstacle_clearance_m: ">= 0.5"
  decisions: "== 2"
  decisions_undelivered: "== 0"
  replica_divergence_max_m: "== 0"
  first_detection_s: "<= 8"
  final_max_desired_offset_m: "<= 2.5"
  bandwidth_saving: ">= 100"
