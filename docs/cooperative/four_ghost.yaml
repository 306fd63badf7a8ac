# cooperative_four with collision radii of 0.5 m instead of 9.6 m (curriculum phase 1, as
# pair_ghost.yaml for the pair; docs/cooperative.md). Everything else is cooperative_four's.
version: 1
name: cooperative_four_ghost
description: cooperative_four with 0.5 m collision radii (curriculum phase 1).
aircraft:
  - name: ownship_0
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    r_collision: 0.5
    start: {x: 9.6, y: 9.6, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 310.4, y: 190.4, radius: 28.8}
  - name: ownship_1
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    r_collision: 0.5
    start: {x: 9.6, y: 190.4, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 310.4, y: 9.6, radius: 28.8}
  - name: ownship_2
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    r_collision: 0.5
    start: {x: 310.4, y: 190.4, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 9.6, y: 9.6, radius: 28.8}
  - name: ownship_3
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    r_collision: 0.5
    start: {x: 310.4, y: 9.6, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 9.6, y: 190.4, radius: 28.8}
observation:
  n_intruders: 3
reward_mode: shared
