# Point-mass variant of target-detection.yaml: every vehicle is a planar double integrator with
# uncertain mass and drag (true values within +-30 % of nominal, seeded per vehicle) and
# amplitude/rate-limited thrust (8 N, 40 N/s), driven by the Theorem 2.4.1 adaptive
# compensator tracking its own team reference (agents/vehicle_kinds.py).
# Section 10.3.3, Figures 10.5-10.6: 4 vehicles survey on a sinusoid (phase pi) through
# obstacles; a vehicle whose actual position comes within 20 m of the target reports it to
# the Master (centralized, 0.5 s link delay), which sends the two vehicles whose canonical
# references are closest; they blend to the target (8 s), with beta/8 inside the pair so both
# fit within 0.5 m (spec §3.3), report when they are within 0.5 m, and the Master orders them
# back to the team trajectory (10 s blend).
# Seed robustness (issue 14; benchmarks/seed_robustness.py): the investigators close their
# pair spacing over the whole 8 s transit (ramp_s = blend_s), tight only near the target (with
# it lowered over 2 s, seed 3 came within 0.39 m at 8.3 s).  With the dissertation's reference
# alone, 21 of seeds 1-32 passed; the failures were the real vehicles lagging references that
# asked for more than 8 N gives: at seed 8 vehicle 1's reference, started 2.9 m from the
# desired point beside obstacle (2.5, -4), accelerated at 4-6 m/s^2, then two references met
# at 0.67 m and were kicked apart at 26 m/s^2; the vehicles lagged 0.5 and 0.9 m and came
# within 0.16 m at 1.6 s while their references stayed 1.45 m apart.  Elsewhere a reference
# grazing an obstacle at 2 m/s was turned at 16 m/s^2 and its vehicle, 0.6 m behind, passed
# 0.30 m from it (seed 9, 7.6 s).  What the physics needs is a reference that turns early and
# gently, not a lower limit (an acceleration limit of 2-2.5 m/s^2 caps (10.7)-(10.8) too and
# cost collisions in the regroup: 3 of seeds 1-16 passed), so the reference gets the
# anticipatory terms (EXTENSION, reference.* below):
# * closing_damping 8 1/s within r_damping 2 m: references closing on each other are pushed
#   apart in proportion to the closing speed before the steep part of (10.7) (with 4 m the
#   returning investigators were braked into the cloud: 7 of 16 passed);
# * obstacle_damping 4 1/s within r_obstacle_damping 3 m: the same for a reference heading
#   for an obstacle (clearance of seed 9: 0.30 -> 0.98 m).
# Measured: seeds 1-40 all pass (min separation 0.64-0.84 m, obstacle clearance >= 0.65 m,
# tracking RMS <= 0.05 m).
name: target-detection-pointmass
description: detect a target at 20 m, send the two closest, regroup (Sec. 10.3.3), point-mass vehicles
duration_s: 45
dt_ref: 0.01
seed: 7
observer: 1
reference: {closing_damping: 8.0, r_damping: 2.0, obstacle_damping: 4.0, r_obstacle_damping: 3.0}
team:
  kind: pointmass
  perturbation: 0.3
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
      - {vehicles: payload, trajectory: payload, blend_s: 12, pair_beta_scale: 0.125, ramp_s: 12}
  - number: 3
    name: regroup
    actions:
      - {vehicles: payload, trajectory: "task:1", blend_s: 14, pair_beta_scale: 1.0, ramp_s: 2}
  - number: 4
    name: lost
    actions:
      - {vehicles: payload, deactivate: true}
# Decisions stamped ahead (lead_s: auto, docs/reliable-delivery.md): under a lossy link every
# receiver replayed decisions stamped when they were issued (20 % loss / 1 s: 18 of seeds 1-40
# passed, 11 collided; 40 % / 2 s: 17 runs stopped on a singular Theta_r).  The lead starts
# the investigation later (up to 6 s after the report, the team further along its survey), and
# an 8 s transit then asked more than 8 N gives (seed 5 at 1 s delay, no loss: 3.2 m lag,
# tracking RMS 0.38 m), so the pair blends over 12 s (and closes its spacing over the same
# 12 s), and returns over 14 s (a regroup that loss delays starts further from the team).
# Measured over seeds 1-40: own link 40, 20 % / 1 s 36 (0 collisions; 4 save < 100x),
# 40 % / 2 s 0 collisions, no run stopped (docs/reliable-delivery.md).
rules:
  - {on: target_detected, task: 2, select: 2, lead_s: auto}
  - {on: target_reached, task: 3, lead_s: auto}
  - {on: vehicle_lost, task: 4}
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
