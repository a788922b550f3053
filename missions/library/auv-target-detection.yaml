# AUV variant of target-detection.yaml (Section 10.3.3, Figures 10.5-10.6, the underwater
# application Chapter 10 was written for): 4 SQUID-2 vehicles (agents/auv_kind.py: true
# parameters within +-10 % of nominal, seeded per vehicle; the Sec. 6.4 indirect adaptive law
# knowing none of them; |tau_i| <= 30 N, N m through the reference input; each tracks its team
# reference with the point a_off = 1 m ahead of its centre of gravity).
# Reference parameters the vehicles can follow: SQUID-2 tops out near 1.5 m/s at 30 N and
# turns on radii of a few metres, so the survey runs at 0.5 m/s with a gentle wave (amplitude
# 4 m, period 60 s: peak lateral speed 0.42 m/s, curvature radius >= 6 m), the team
# reference is slower (omega0 = 0.35 rad/s, zeta = 1), the vehicles start 2 m apart on a line
# with beta = 32 (equilibrium spacing (beta/|alpha|)^(1/6) = 2 m, so the start exerts little
# force), the pair inside the payload keeps the original beta 0.0625 (0.71 m) and the
# investigation/regroup blends last 50 s (peak blend speed about 0.6 m/s over 20 m); obstacles
# and the target are placed for this slower, flatter survey, with a softer obstacle term
# (gamma = 2).  a_off = 1 m, well above a_s ~ 0.2: with the kind's default 0.4 m the two
# investigators, nearly stopped at the target, must reverse for the regroup and enter the
# saturated bang-bang yaw oscillation of spec §9.5 (tracking error up to 19 m, collisions);
# with the original obstacle layout on the lanes (gamma = 8) the deflections saturated tau too.
name: auv-target-detection
description: detect a target at 20 m, send the two closest, regroup (Sec. 10.3.3), SQUID-2 AUVs
duration_s: 200
dt_ref: 0.01
seed: 7
observer: 1
reference: {omega0: 0.35, zeta: 1.0, beta: 32.0, gamma: 2.0}
team:
  kind: auv
  options: {a_off: 1.0}
  vehicles:
    - {id: 1, role: master, position: [0, -3], options: {seed: 1}}
    - {id: 2, position: [0, -1], options: {seed: 2}}
    - {id: 3, position: [0, 1], options: {seed: 3}}
    - {id: 4, position: [0, 3], options: {seed: 4}}
decision_making: {mode: centralized, master: 1}
obstacles: [[12, 9], [26, -10], [40, 9], [54, -10]]
targets:
  - {position: [16, -18], detection_radius: 20, identification_radius: 0.5, investigators: 2}
trajectories:
  survey: {type: sinusoid, origin: [0, 0], velocity: [0.5, 0], amplitude: [0, 4], period: 60,
           phase: 3.141592653589793}
tasks:
  - number: 1
    name: survey
    actions: [{vehicles: all, trajectory: survey}]
  - number: 2
    name: investigate
    actions:
      - {vehicles: payload, trajectory: payload, blend_s: 50, pair_beta_scale: 0.001953125, ramp_s: 10}
  - number: 3
    name: regroup
    actions:
      - {vehicles: payload, trajectory: "task:1", blend_s: 70, pair_beta_scale: 1.0, ramp_s: 10}
# Decisions stamped ahead (lead_s: auto, docs/reliable-delivery.md): stamped when issued,
# every receiver replayed them under loss, and at 40 % loss / 2 s delay 8 of seeds 1-40
# collided.  With the lead, a regroup that loss delays starts far behind the team, and a 50 s
# return left the investigators 2.7 m behind their references (tracking RMS 0.38 m, seed 2);
# they return over 70 s.  Measured over seeds 1-40: own link, 20 % / 1 s and 40 % / 2 s all 40.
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
  final_max_desired_offset_m: "<= 2.5"
  bandwidth_saving: ">= 100"
