# acas_marl scenario 'cooperative_four' (format: docs/scenarios.md)
version: 1
name: cooperative_four
description: Four learning aircraft crossing the airspace corner to corner, with a shared reward.
airspace:
  width: 320.0
  height: 200.0
dt: 0.1
t_episode: 10.0
aircraft:
- name: ownship_0
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: 9.6
    y: 9.6
    psi: {uniform: [-3.0, 3.0]}
    psi_relative_to_goal: true
  goal:
    x: 310.4
    y: 190.4
    radius: 28.8
- name: ownship_1
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: 9.6
    y: 190.4
    psi: {uniform: [-3.0, 3.0]}
    psi_relative_to_goal: true
  goal:
    x: 310.4
    y: 9.6
    radius: 28.8
- name: ownship_2
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: 310.4
    y: 190.4
    psi: {uniform: [-3.0, 3.0]}
    psi_relative_to_goal: true
  goal:
    x: 9.6
    y: 9.6
    radius: 28.8
- name: ownship_3
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: 310.4
    y: 9.6
    psi: {uniform: [-3.0, 3.0]}
    psi_relative_to_goal: true
  goal:
    x: 9.6
    y: 190.4
    radius: 28.8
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
  heading_encoding: ego
  n_intruders: 3
  speed_scale: null
  length_scale: null
  intruder_features: relative
reward_mode: independent
traffic_count: null
