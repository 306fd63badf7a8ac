# acas_marl scenario 'paper' (format: docs/scenarios.md)
version: 1
name: paper
description: Table 1 of the paper with the geometry of docs/model.md#reading-the-paper.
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
    psi: {uniform: [-3.0, 3.0]}
    psi_relative_to_goal: true
  goal:
    x: 291.2
    y: 100.0
    radius: 28.8
- name: traffic_0
  control: straight
  speed: 40.0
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
  goal: null
reward:
  r_goal: 1000.0
  r_collision: -1000.0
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
reward_mode: independent
