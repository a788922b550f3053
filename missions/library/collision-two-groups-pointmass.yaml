# Point-mass variant of collision-two-groups.yaml: every vehicle is a planar double integrator with
# uncertain mass and drag (true values within +-30 % of nominal, seeded per vehicle) and
# amplitude/rate-limited thrust (8 N, 40 N/s), driven by the Theorem 2.4.1 adaptive
# compensator tracking its own team reference (agents/vehicle_kinds.py).
# Section 10.3.2 (b2), Figure 10.4 "Two groups": groups of 3 and 5 vehicles on sinusoids in
# phase opposition, so the desired trajectories cross at x = 0, 10, 20 m ("repeatedly
# collide"), with obstacles about 3 m from the crossings (spec §3.2).  No messages.
# The references (EXTENSION, reference.* below) get the anticipatory terms, not a limit:
# * closing_damping = 8 1/s within r_damping = 3.5 m: with the short-range (10.7) alone the
#   5 m/s head-on crossings are stopped within about 1 m at 40-90 m/s^2, which no 8 N vehicle
#   follows (vehicles within a few cm of each other, kept as a test); pairs that close on each
#   other are pushed apart in proportion to the closing speed from 3.5 m on, so the references
#   part early and gently (within 3 m: seeds 25 and 37 of 1-40 collide at a crossing; within
#   4 m the cloud is spread so wide that the final offset fails at 4 of seeds 1-10);
# * obstacle_damping = 4 1/s within r_obstacle_damping = 3 m: the same for a reference heading
#   for an obstacle;
# * the references start at rest (spec §6.11 allows it): started at the desired velocity,
#   interleaved groups at the origin close at 5 m/s from 1 m apart.
# Before (issue 14) the references were limited to accel_max = 2 m/s^2 (what the vehicle can
# do: (8 N - 2.4 N drag at 3 m/s) / 2.6 kg = 2.15 m/s^2) with closing damping within 4 m: the
# limit capped the obstacle term (10.8) too, and at 9 of seeds 1-10 a reference was pressed
# against an obstacle by the crowd at a crossing (clearance 0.30 m, seed 7 at 9.9 s) or the
# final offset exceeded 2.5 m (seed 1: 2.508 m).  Measured now (benchmarks/seed_robustness.py):
# seeds 1-40 all pass; min separation 0.62-0.95 m, obstacle clearance >= 0.91 m, tracking
# RMS 0.015-0.046 m, final offset 1.94-2.49 m (the last crossing is at t = 30 s, the end: the
# margin of that criterion is small at some seeds).
name: collision-two-groups-pointmass
description: groups of 3 and 5 on crossing sinusoids with obstacles, no messages (Sec. 10.3.2, b2), point-mass vehicles
duration_s: 30
dt_ref: 0.01
seed: 5
reference: {closing_damping: 8.0, r_damping: 3.5, obstacle_damping: 4.0, r_obstacle_damping: 3.0}
team:
  kind: pointmass
  perturbation: 0.3
  vehicles:
    - {id: 1, velocity: [0, 0]}
    - {id: 2, velocity: [0, 0]}
    - {id: 3, velocity: [0, 0]}
    - {id: 4, velocity: [0, 0]}
    - {id: 5, velocity: [0, 0]}
    - {id: 6, velocity: [0, 0]}
    - {id: 7, velocity: [0, 0]}
    - {id: 8, velocity: [0, 0]}
  groups: {g1: [1, 2, 3], g2: [4, 5, 6, 7, 8]}
obstacles: [[4, 5.5], [6, -6.5], [10, 3], [14, -6], [16, 9], [20, -3]]
trajectories:
  wave1: {type: sinusoid, origin: [0, 0], velocity: [1, 0], amplitude: [0, 8], period: 20}
  wave2: {type: sinusoid, origin: [0, 0], velocity: [1, 0], amplitude: [0, 8], period: 20,
          phase: 3.141592653589793}
tasks:
  - number: 1
    name: transit
    actions:
      - {vehicles: g1, trajectory: wave1}
      - {vehicles: g2, trajectory: wave2}
criteria:
  tracking_rms_m: "<= 0.3"
  saturation_violations: "== 0"
  min_separation_m: ">= 0.5"
  collisions: "== 0"
  min_obstacle_clearance_m: ">= 0.5"
  comm_messages: "== 0"
  replica_divergence_max_m: "== 0"
  final_max_desired_offset_m: "<= 2.5"
  bandwidth_saving: ">= 100"
