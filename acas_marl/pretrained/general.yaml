# acas_marl scenario 'general_train' (format: docs/scenarios.md)
version: 1
name: general_train
description: Training mixture of the general policy, 0-3 intruders from any bearing at 20-60 m/s.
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
    choice:
    - x: 9.6
      y: 100.0
      psi: {uniform: [-3.0, 3.0]}
      psi_relative_to_goal: true
    - x: {uniform: [9.6, 120.0]}
      y: {uniform: [60.0, 140.0]}
      psi: {uniform: [-10.0, 10.0]}
      psi_relative_to_goal: true
    weights: [0.7, 0.3]
  goal:
    x: 291.2
    y: 100.0
    radius: 28.8
- name: traffic_0
  control: straight
  speed: {uniform: [20.0, 60.0]}
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    choice:
    - x: 310.4
      y: 190.4
      psi: {uniform: [185.0, 245.0]}
      psi_relative_to_goal: false
    - x: 310.4
      y: 9.6
      psi: {uniform: [115.0, 175.0]}
      psi_relative_to_goal: false
    - relative_to: ownship
      t_cpa: {uniform: [1.0, 6.0]}
      d_cpa: {uniform: [-40.0, 40.0]}
      approach_angle: {uniform: [-180.0, 180.0]}
    - relative_to: ownship
      t_cpa: {uniform: [1.0, 6.0]}
      d_cpa: {uniform: [-20.0, 20.0]}
      approach_angle: {uniform: [160.0, 200.0]}
    - relative_to: ownship
      t_cpa: {uniform: [1.0, 6.0]}
      d_cpa: {uniform: [-20.0, 20.0]}
      approach_angle: {uniform: [-20.0, 20.0]}
    weights: [0.1, 0.1, 0.5, 0.1, 0.2]
  goal: null
- name: traffic_1
  control: straight
  speed: {uniform: [20.0, 60.0]}
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    choice:
    - relative_to: ownship
      t_cpa: {uniform: [1.0, 6.0]}
      d_cpa: {uniform: [-40.0, 40.0]}
      approach_angle: {uniform: [-180.0, 180.0]}
    - relative_to: ownship
      t_cpa: {uniform: [1.0, 6.0]}
      d_cpa: {uniform: [-20.0, 20.0]}
      approach_angle: {uniform: [-20.0, 20.0]}
    weights: [0.8, 0.2]
  goal: null
- name: traffic_2
  control: straight
  speed: {uniform: [20.0, 60.0]}
  a_lat_max: 39.2266
  r_collision: 9.6
  start:
    relative_to: ownship
    t_cpa: {uniform: [1.0, 6.0]}
    d_cpa: {uniform: [-40.0, 40.0]}
    approach_angle: {uniform: [-180.0, 180.0]}
  goal: null
reward:
  r_goal: 1000.0
  r_collision: -1000.0
  r_timeout: -1000.0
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
  n_intruders: 3
  speed_scale: 60.0
  length_scale: 377.36
  intruder_features: relative
reward_mode: independent
traffic_count:
  counts:
  - 0
  - 1
  - 2
  - 3
  weights:
  - 0.1
  - 0.6
  - 0.2
  - 0.1
