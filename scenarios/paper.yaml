# paper: the scenario of the paper (Table 1), with the geometry of
# docs/model.md#reading-the-paper.
# The default: acas_marl.parallel_env() and every CLI command use it. It loads to a Scenario
# equal to acas_marl.sim.scenario.paper(), so it gives exactly the same episodes for the same seeds.
# One learning ownship flies East to its goal; one straight-flying intruder comes from the
# North-East or South-East corner, with equal probability, towards the ownship's path.
# Format: docs/scenarios.md.
version: 1
name: paper
description: Table 1 of the paper with the geometry of docs/model.md#reading-the-paper.
airspace: {width: 320.0, height: 200.0}   # m
dt: 0.01          # s: 100 decisions per second
t_episode: 10.0   # s: at most 1000 steps
aircraft:
  - name: ownship
    control: learn
    speed: 40.0        # m/s
    a_lat_max_g: 4     # 4 g = 39.2266 m/s^2
    r_collision: 9.6   # m: NMAC when two aircraft are closer than 19.2 m
    start:
      x: 9.6
      y: 100.0
      psi: {uniform: [-3.0, 3.0]}   # deg, relative to the goal bearing: Table 1's [0,3] U [357,360]
      psi_relative_to_goal: true
    goal: {x: 291.2, y: 100.0, radius: 28.8}   # d_goal(0) = 281.6 m
  - name: traffic_0
    control: straight
    speed: 40.0
    a_lat_max_g: 4
    r_collision: 9.6
    start:
      choice:
        - {x: 310.4, y: 190.4, psi: {uniform: [185.0, 245.0]}}   # North-East corner
        - {x: 310.4, y: 9.6, psi: {uniform: [115.0, 175.0]}}     # South-East corner
    goal: null
reward:
  r_goal: 1000.0
  r_collision: -1000.0
  d_safe_factor: 4.0   # D_safe = 4 r_collision = 38.4 m
  k_phi_goal: 4.0
  k_d_cpa: 4.0
  k_d_dev: 0.5
  k_d_goal: 4.0
  d_devmax: null       # d_goal(0) / 2 = 140.8 m
  time_discount: true
observation:
  normalise: true
  heading_encoding: paper
  n_intruders: 1
reward_mode: independent
