# cooperative_four: four learning aircraft, one from each corner of the airspace to the
# opposite corner. Flown straight, all four reach the centre at about the same moment (after
# about 4.4 s), so each must resolve three conflicts at once. Each observes all three others
# (observation.n_intruders: 3, so 5 + 3 * 3 = 14 features), ordered by threat. reward_mode:
# shared, so each receives the mean reward of the aircraft still flying.
# Format: docs/scenarios.md.
version: 1
name: cooperative_four
description: Four learning aircraft crossing the airspace corner to corner, with a shared reward.
aircraft:
  - name: ownship_0
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start: {x: 9.6, y: 9.6, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 310.4, y: 190.4, radius: 28.8}
  - name: ownship_1
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start: {x: 9.6, y: 190.4, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 310.4, y: 9.6, radius: 28.8}
  - name: ownship_2
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start: {x: 310.4, y: 190.4, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 9.6, y: 9.6, radius: 28.8}
  - name: ownship_3
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start: {x: 310.4, y: 9.6, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 9.6, y: 190.4, radius: 28.8}
observation:
  n_intruders: 3
reward_mode: shared
