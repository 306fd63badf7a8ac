# The study of docs/cooperative.md: scenarios/cooperative_pair.yaml where only ownship_0 learns
# and ownship_1 flies straight along its initial heading (the paper regime). Same encounters.
version: 1
name: cooperative_pair_one_learns
description: cooperative_pair where only ownship_0 learns; ownship_1 flies straight (the paper's regime).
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
    control: straight
    speed: 40.0
    a_lat_max_g: 4
    start:
      x: 9.6
      y: 190.4
      psi: {uniform: [-3.0, 3.0]}
      psi_relative_to_goal: true
    goal: {x: 310.4, y: 9.6, radius: 28.8}
reward_mode: independent
