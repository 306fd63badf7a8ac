# overtaking: a slower intruder ahead on the same track. The ownship (40 m/s) flies East to its
# goal as in the paper; a straight-flying intruder at 20 m/s starts 50-80 m ahead of it, close to
# its track and heading East too, so the ownship closes at about 20 m/s and must pass it.
# Format: docs/scenarios.md.
version: 1
name: overtaking
description: Overtaking a slower (20 m/s) intruder ahead on the same track.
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
    speed: 20.0
    a_lat_max_g: 4
    start:
      x: {uniform: [60.0, 90.0]}
      y: {uniform: [97.0, 103.0]}
      psi: {uniform: [-2.0, 2.0]}   # deg: East +- 2
