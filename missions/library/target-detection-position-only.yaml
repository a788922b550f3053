# Position-only variant of target-detection-pointmass.yaml (issue 8, part 5): each vehicle measures
# its position only (quantised to 5 mm, Gaussian noise 5 mm, one sample per 10 ms tick) and its
# Theorem 2.4.1 compensator uses the velocity reconstructed by the Chapter 7 observer
# (agents/position_sensing.py).  Same pass criteria as the full-state mission.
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
# Seed robustness (issue 14): the same reference as target-detection-pointmass.yaml (closing
# damping 8 1/s within 2 m, obstacle damping 4 1/s within 3 m; see there for why).  Measured with
# benchmarks/seed_robustness.py: seeds 1-40, 39 pass (before: 5 of 8); seed 8 fails its
# obstacle clearance.
name: target-detection-position-only
description: target detection (Sec. 10.3.3) with point-mass vehicles that measure position only (Ch. 7 observer)
duration_s: 45
dt_ref: 0.01
seed: 7
observer: 1
reference: {closing_damping: 8.0, r_damping: 2.0, obstacle_damping: 4.0, r_obstacle_damping: 3.0}
team:
  kind: pointmass
  perturbation: 0.3
  options: {position_only: 1, position_quantum: 0.005, position_noise_std: 0.005}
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
# Decisions stamped ahead (lead_s: auto, docs/reliable-delivery.md), with the point-mass
# variant's 12 s transit and a 14 s return: stamped when issued, every receiver replayed them
# under loss (20 % / 1 s: 17 of seeds 1-40 passed, 13 collided; 40 % / 2 s: 21 runs stopped
# on a singular Theta_r), and with the lead alone a regroup that loss delayed sent the
# investigators back from far behind the team in 10 s, which the observer-based loop did not
# survive (Theta_r singular at 32 s, seed 1).  Measured over seeds 1-40: own link 39 (seed 8),
# 20 % / 1 s 35 (0 collisions; 4 save < 100x), 40 % / 2 s 1 collision, no run stopped.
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
