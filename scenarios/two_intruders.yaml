# two_intruders: the paper's encounter with both intruders at once. One straight-flying
# intruder comes from the North-East corner and one from the South-East corner, each with the
# paper's heading range, and the ownship observes both (observation.n_intruders: 2, so its
# observation has 5 + 3 * 2 = 11 features).
# Format: docs/scenarios.md.
version: 1
name: two_intruders
description: The paper's two traffic corners at once; the ownship observes both intruders.
aircraft:
  - name: ownship
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: 9.6
      y: 100.0
      psi: {uniform: [-3.0, 3.0]}
      psi_relative_to_goal: true
    goal: {x: 291.2, y: 100.0, radius: 28.8}
  - name: traffic_0
    control: straight
    speed: 40.0
    a_lat_max_g: 4
    start: {x: 310.4, y: 190.4, psi: {uniform: [185.0, 245.0]}}   # North-East corner
  - name: traffic_1
    control: straight
    speed: 40.0
    a_lat_max_g: 4
    start: {x: 310.4, y: 9.6, psi: {uniform: [115.0, 175.0]}}     # South-East corner
observation:
  n_intruders: 2
