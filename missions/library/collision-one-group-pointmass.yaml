# Point-mass variant of collision-one-group.yaml: every vehicle is a planar double integrator with
# uncertain mass and drag (true values within +-30 % of nominal, seeded per vehicle) and
# amplitude/rate-limited thrust (8 N, 40 N/s), driven by the Theorem 2.4.1 adaptive
# compensator tracking its own team reference (agents/vehicle_kinds.py).
# Section 10.3.2 (b1), Figure 10.4 "One group": 4 vehicles on a sinusoid (A = 8 m, period
# 20 s, 1 m/s along x) through six point obstacles (spec §3.2 layout).  No decisions, so the
# team sends nothing at all: collision and obstacle avoidance come from (10.7)-(10.8).
# Seed robustness (issue 14, benchmarks/seed_robustness.py): with the dissertation's reference
# alone 27 of seeds 1-40 passed; the 13 failures were collisions (seed 7: 0.35 m at 13.2 s,
# vehicles lagging references that (10.7)-(10.8) turned sharply in the cloud's passes between
# the obstacles).  The references get the anticipatory terms of target-detection-pointmass.yaml
# (closing damping 8 1/s within 2 m, obstacle damping 4 1/s within 3 m): seeds 1-40 all pass
# (min separation 0.79-0.87 m, obstacle clearance >= 1.07 m, tracking RMS <= 0.037 m, final
# offset <= 1.15 m).
name: collision-one-group-pointmass
description: 4 vehicles on a sinusoid through obstacles, no messages (Sec. 10.3.2, b1), point-mass vehicles
duration_s: 30
dt_ref: 0.01
seed: 3
reference: {closing_damping: 8.0, r_damping: 2.0, obstacle_damping: 4.0, r_obstacle_damping: 3.0}
team:
  kind: pointmass
  perturbation: 0.3
  vehicles: [{id: 1}, {id: 2}, {id: 3}, {id: 4}]
obstacles: [[4, 5.5], [8, 3], [10, -0.5], [13, -5], [15.5, -8.5], [20, 2.5]]
trajectories:
  wave: {type: sinusoid, origin: [0, 0], velocity: [1, 0], amplitude: [0, 8], period: 20}
tasks:
  - number: 1
    name: transit
    actions: [{vehicles: all, trajectory: wave}]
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
