# heldout_wide: a held-out test of the general policy (docs/generalisation.md) in another
# airspace: 640 m x 400 m (four times the paper's), the ownship crossing it West to East
# (580 m to its goal, 20 s), one 40 m/s intruder placed by its closest approach: any approach
# angle, t_cpa 1-10 s, d_cpa within 40 m. The policy fixes its observation's length scale to
# the paper airspace's diagonal, so its features keep their meaning here.
# Format: docs/scenarios.md.
version: 1
name: heldout_wide
description: Held out - a 640 m x 400 m airspace, 20 s episodes, one intruder from any angle.
airspace: {width: 640.0, height: 400.0}
t_episode: 20.0
aircraft:
  - name: ownship
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start: {x: 20.0, y: 200.0, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 600.0, y: 200.0, radius: 28.8}
  - name: traffic_0
    control: straight
    speed: 40.0
    a_lat_max_g: 4
    start:
      relative_to: ownship
      t_cpa: {uniform: [1.0, 10.0]}
      d_cpa: {uniform: [-40.0, 40.0]}
      approach_angle: {uniform: [-180.0, 180.0]}
