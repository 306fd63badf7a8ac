# heldout_three: a held-out test of the general policy (docs/generalisation.md): three
# intruders in every encounter (training: 0-3, three in 20 % of encounters), at fixed speeds
# 30, 45 and 55 m/s, each placed by its closest approach with the paper's ownship: any approach
# angle, t_cpa 1.5-6 s, d_cpa within 40 m.
# Format: docs/scenarios.md.
version: 1
name: heldout_three
description: Held out - three intruders at once (30, 45, 55 m/s) from any approach angle.
aircraft:
  - name: ownship
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start: {x: 9.6, y: 100.0, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 291.2, y: 100.0, radius: 28.8}
  - name: traffic_0
    control: straight
    speed: 30.0
    a_lat_max_g: 4
    start: &rel
      relative_to: ownship
      t_cpa: {uniform: [1.5, 6.0]}
      d_cpa: {uniform: [-40.0, 40.0]}
      approach_angle: {uniform: [-180.0, 180.0]}
  - name: traffic_1
    control: straight
    speed: 45.0
    a_lat_max_g: 4
    start: *rel
  - name: traffic_2
    control: straight
    speed: 55.0
    a_lat_max_g: 4
    start: *rel
observation:
  n_intruders: 3
