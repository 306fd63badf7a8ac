# crossing: a 90 deg crossing. The ownship flies East to its goal as in the paper; a
# straight-flying intruder starts at the South edge and flies North (from the ownship's right),
# reaching the ownship's track after about 2.3 s, when the ownship is near x = 100 m. The
# intruder's start x spreads the geometry from a collision course to a near miss behind.
# Format: docs/scenarios.md.
version: 1
name: crossing
description: 90 deg crossing with an intruder flying North from the ownship's right.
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
    start:
      x: {uniform: [95.0, 130.0]}
      y: 9.6
      psi: {uniform: [87.0, 93.0]}   # deg: North +- 3
