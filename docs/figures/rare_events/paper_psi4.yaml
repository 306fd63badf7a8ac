# paper_psi4: the paper scenario with the ownship heading offset drawn from U(-4, 4) deg instead
# of U(-3, 3): the shipped policy fails at the edge of that range (docs/rare_events.md), so
# its P(NMAC) here is ~4e-4, the validation case between straight flight and the paper.
# Format: docs/scenarios.md.
version: 1
name: paper_psi4
description: The paper scenario with the ownship heading offset from U(-4, 4) deg.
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
      psi: {uniform: [-4.0, 4.0]}   # deg, relative to the goal bearing (paper: 3)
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
