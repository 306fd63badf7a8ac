# acas_marl scenario 'paper-failure-0' (format: docs/scenarios.md)
version: 1
name: paper-failure-0
description: NMAC encounter 0 of policy pretrained found by acas-marl stress (seed 0); min separation
  12.343 m
airspace:
  width: 320.0
  height: 200.0
dt: 0.1
t_episode: 10.0
aircraft:
- name: ownship
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: 9.6
    y: 100.0
    psi: 357.636862815104
    psi_relative_to_goal: false
  goal:
    x: 291.2
    y: 100.0
    radius: 28.8
- name: traffic_0
  control: turns
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: 310.4
    y: 190.4
    psi: 209.16398921222802
    psi_relative_to_goal: false
  goal: null
  turns:
    max_rate: 10.0
    interval: 2.0
    rates: [6.402410611884097, 7.077389408168592, -2.2644167484219935, 9.6036378915571, -7.210691184570985]
reward:
  r_goal: 1000.0
  r_collision: -1000.0
  r_timeout: 0.0
  d_safe_factor: 4.0
  k_phi_goal: 4.0
  k_d_cpa: 4.0
  k_d_dev: 0.5
  k_d_goal: 4.0
  d_devmax: null
  time_discount: true
observation:
  normalise: true
  heading_encoding: sincos
  n_intruders: 1
  speed_scale: null
  length_scale: null
  intruder_features: paper
reward_mode: independent
traffic_count: null
