# heldout_fast: a held-out test of the general policy (docs/generalisation.md): one intruder at
# 70 m/s, faster than any the policy was trained with (20-60 m/s), placed by its closest
# approach with the paper's ownship: any approach angle, t_cpa 1-6 s, d_cpa within 40 m.
# Format: docs/scenarios.md.
version: 1
name: heldout_fast
description: Held out - one 70 m/s intruder from any approach angle (training saw 20-60 m/s).
aircraft:
  - name: ownship
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start: {x: 9.6, y: 100.0, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 291.2, y: 100.0, radius: 28.8}
  - name: traffic_0
    control: straight
    speed: 70.0
    a_lat_max_g: 4
    start:
      relative_to: ownship
      t_cpa: {uniform: [1.0, 6.0]}
      d_cpa: {uniform: [-40.0, 40.0]}
      approach_angle: {uniform: [-180.0, 180.0]}
