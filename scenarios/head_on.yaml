# head_on: a head-on encounter. The ownship flies East to its goal as in the paper; a
# straight-flying intruder starts ahead of it near the East edge and flies West, almost along
# the reverse of the ownship's track (small offsets in position and heading), so without
# avoidance almost every episode ends in a collision, about 3.5 s in (closing speed 80 m/s).
# Format: docs/scenarios.md.
version: 1
name: head_on
description: Head-on encounter with an intruder flying West on the reverse of the ownship's track.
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
      x: 310.4
      y: {uniform: [90.0, 110.0]}    # m: up to 10 m off the ownship's track
      psi: {uniform: [177.0, 183.0]}  # deg: West +- 3
