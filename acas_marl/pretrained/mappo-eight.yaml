# acas_marl scenario 'cooperative_eight' (format: docs/scenarios.md)
version: 1
name: cooperative_eight
description: Eight learning aircraft on a ring, each crossing the centre to the opposite point, with a
  shared reward.
airspace:
  width: 320.0
  height: 320.0
dt: 0.1
t_episode: 10.0
aircraft:
- name: ownship_0
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: {uniform: [290.0, 310.0]}
    y: {uniform: [150.0, 170.0]}
    psi: {uniform: [-5.0, 5.0]}
    psi_relative_to_goal: true
  goal:
    x: 20.0
    y: 160.0
    radius: 28.8
- name: ownship_1
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: {uniform: [249.0, 269.0]}
    y: {uniform: [249.0, 269.0]}
    psi: {uniform: [-5.0, 5.0]}
    psi_relative_to_goal: true
  goal:
    x: 61.0
    y: 61.0
    radius: 28.8
- name: ownship_2
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: {uniform: [150.0, 170.0]}
    y: {uniform: [290.0, 310.0]}
    psi: {uniform: [-5.0, 5.0]}
    psi_relative_to_goal: true
  goal:
    x: 160.0
    y: 20.0
    radius: 28.8
- name: ownship_3
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: {uniform: [51.0, 71.0]}
    y: {uniform: [249.0, 269.0]}
    psi: {uniform: [-5.0, 5.0]}
    psi_relative_to_goal: true
  goal:
    x: 259.0
    y: 61.0
    radius: 28.8
- name: ownship_4
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: {uniform: [10.0, 30.0]}
    y: {uniform: [150.0, 170.0]}
    psi: {uniform: [-5.0, 5.0]}
    psi_relative_to_goal: true
  goal:
    x: 300.0
    y: 160.0
    radius: 28.8
- name: ownship_5
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: {uniform: [51.0, 71.0]}
    y: {uniform: [51.0, 71.0]}
    psi: {uniform: [-5.0, 5.0]}
    psi_relative_to_goal: true
  goal:
    x: 259.0
    y: 259.0
    radius: 28.8
- name: ownship_6
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: {uniform: [150.0, 170.0]}
    y: {uniform: [10.0, 30.0]}
    psi: {uniform: [-5.0, 5.0]}
    psi_relative_to_goal: true
  goal:
    x: 160.0
    y: 300.0
    radius: 28.8
- name: ownship_7
  control: learn
  speed: 40.0
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    x: {uniform: [249.0, 269.0]}
    y: {uniform: [51.0, 71.0]}
    psi: {uniform: [-5.0, 5.0]}
    psi_relative_to_goal: true
  goal:
    x: 61.0
    y: 259.0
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
