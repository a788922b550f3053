# Section 10.3.3, Figures 10.5-10.6: 4 vehicles survey on a sinusoid (phase pi) through
# obstacles; a vehicle whose actual position comes within 20 m of the target reports it to
# the Master (centralized, 0.5 s link delay), which sends the two vehicles whose canonical
# references are closest; they blend to the target (8 s), with beta/8 inside the pair so both
# fit within 0.5 m (spec §3.3), report when they are within 0.5 m, and the Master orders them
# back to the team trajectory (10 s blend). A vehicle lost and heard again (an outage, see
# docs/reliable-delivery.md) is declared back one link delay ahead: it rejoins the survey
# (10 s blend), without its investigator role (docs/ch10-cooperative.md §1.8).
name: target-detection
description: detect a target at 20 m, send the two closest, regroup (Sec. 10.3.3)
duration_s: 45
dt_ref: 0.01
seed: 7
observer: 1
team:
  kind: ideal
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
      - {vehicles: payload, trajectory: payload, blend_s: 8, pair_beta_scale: 0.125, ramp_s: 2}
  - number: 3
    name: regroup
    actions:
      - {vehicles: payload, trajectory: "task:1", blend_s: 10, pair_beta_scale: 1.0, ramp_s: 2}
  - number: 4
    name: lost
    actions:
      - {vehicles: payload, deactivate: true}
  - number: 5
    name: back
    actions:
      - {vehicles: payload, reactivate: true, trajectory: "task:1", blend_s: 10}
rules:
  - {on: target_detected, task: 2, select: 2, lead_s: auto}
  - {on: target_reached, task: 3, lead_s: auto}
  - {on: vehicle_lost, task: 4}
  - {on: vehicle_back, task: 5, lead_s: 0.5}
link:
  delay_s: 0.5
  retry_s: 2.0
criteria:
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
