# cooperative_pair with collision radii of 0.5 m instead of 9.6 m: the aircraft almost never
# collide, so a policy learns first to fly to its goal (the first phase of the MAPPO curriculum,
# acas_marl/hyperparams/mappo_ghost.yaml; docs/cooperative.md). Everything else, the encounter
# draws included, is cooperative_pair's.
version: 1
name: cooperative_pair_ghost
description: cooperative_pair with 0.5 m collision radii (curriculum phase 1).
aircraft:
  - name: ownship_0
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    r_collision: 0.5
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
    r_collision: 0.5
    start:
      x: 9.6
      y: 190.4
      psi: {uniform: [-3.0, 3.0]}
      psi_relative_to_goal: true
    goal: {x: 310.4, y: 9.6, radius: 28.8}
reward_mode: shared
