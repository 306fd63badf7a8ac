# cooperative_pair: two learning aircraft with crossing goals and no scripted traffic.
# ownship_0 flies from the South-West corner to the North-East one, ownship_1 from the
# North-West corner to the South-East one; flown straight, both reach the centre of the
# airspace at the same moment (after about 4.4 s), so they must resolve the conflict between
# them. reward_mode: shared, so each receives the mean of both rewards every step: a collision
# costs both, and neither gains by pushing the other off its path (a cooperative task; with
# independent rewards each would be trained on its own reward only).
# Format: docs/scenarios.md.
version: 1
name: cooperative_pair
description: Two learning aircraft on crossing diagonals to their goals, with a shared reward.
aircraft:
  - name: ownship_0
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: 9.6
      y: 9.6
      psi: {uniform: [-3.0, 3.0]}
      psi_relative_to_goal: true
    goal: {x: 310.4, y: 190.4, radius: 28.8}
  - name: ownship_1
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: 9.6
      y: 190.4
      psi: {uniform: [-3.0, 3.0]}
      psi_relative_to_goal: true
    goal: {x: 310.4, y: 9.6, radius: 28.8}
reward_mode: shared
