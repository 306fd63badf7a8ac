# general_train: the training distribution of the shipped `general` policy (docs/generalisation.md).
# One learning ownship flies East to the paper's goal; 0 to 3 straight-flying intruders
# (traffic_count) at speeds drawn per encounter from 20 to 60 m/s (half to one and a half times
# the ownship's 40 m/s). Each intruder's start is a weighted mixture of encounter families:
#   - encounters placed by their closest approach with the ownship (relative starts): any
#     approach angle, and weighted extras for head-on and same-heading (overtaking and
#     overtaken) geometries; traffic_0 also the paper's two corners;
#   - the ownship starts on the West edge as in the paper (so intruders come from ahead and the
#     sides) or further East (so a faster intruder can come from behind).
# The airspace, goal, time and reward are the paper's, except that a timeout costs as much as a
# collision (reward.r_timeout; without it PPO learned to flee every encounter and never reach
# the goal: docs/generalisation.md, "What was tried"). The observation is fixed for every
# scenario the policy flies: sin/cos headings, K = 3 intruders (padded when fewer fly), and
# normalisers fixed to V_max = 60 m/s and D = 377.36 m (the paper airspace's diagonal), so the
# features mean the same in the shipped scenarios, whose fastest aircraft flies 40 m/s; each
# intruder is seen with its bearing, relative heading and speed besides the paper's d_sep, d_cpa
# and v_closing (intruder_features: relative): the triple does not say where an intruder is.
# Format: docs/scenarios.md.
version: 1
name: general_train
description: Training mixture of the general policy, 0-3 intruders from any bearing at 20-60 m/s.
dt: 0.1
t_episode: 10.0
traffic_count:
  counts: [0, 1, 2, 3]
  weights: [0.1, 0.6, 0.2, 0.1]
aircraft:
  - name: ownship
    control: learn
    speed: 40.0
    a_lat_max_g: 4
    start:
      choice:
        - {x: 9.6, y: 100.0, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
        - {x: {uniform: [9.6, 120.0]}, y: {uniform: [60.0, 140.0]}, psi: {uniform: [-10.0, 10.0]}, psi_relative_to_goal: true}
      weights: [0.7, 0.3]
    goal: {x: 291.2, y: 100.0, radius: 28.8}
  - name: traffic_0
    control: straight
    speed: {uniform: [20.0, 60.0]}
    a_lat_max_g: 4
    start:
      choice:
        - {x: 310.4, y: 190.4, psi: {uniform: [185.0, 245.0]}}   # the paper's North-East corner
        - {x: 310.4, y: 9.6, psi: {uniform: [115.0, 175.0]}}     # and South-East corner
        - {relative_to: ownship, t_cpa: {uniform: [1.0, 6.0]}, d_cpa: {uniform: [-40.0, 40.0]}, approach_angle: {uniform: [-180.0, 180.0]}}
        - {relative_to: ownship, t_cpa: {uniform: [1.0, 6.0]}, d_cpa: {uniform: [-20.0, 20.0]}, approach_angle: {uniform: [160.0, 200.0]}}
        - {relative_to: ownship, t_cpa: {uniform: [1.0, 6.0]}, d_cpa: {uniform: [-20.0, 20.0]}, approach_angle: {uniform: [-20.0, 20.0]}}
      weights: [0.1, 0.1, 0.5, 0.1, 0.2]
  - name: traffic_1
    control: straight
    speed: {uniform: [20.0, 60.0]}
    a_lat_max_g: 4
    start:
      choice:
        - {relative_to: ownship, t_cpa: {uniform: [1.0, 6.0]}, d_cpa: {uniform: [-40.0, 40.0]}, approach_angle: {uniform: [-180.0, 180.0]}}
        - {relative_to: ownship, t_cpa: {uniform: [1.0, 6.0]}, d_cpa: {uniform: [-20.0, 20.0]}, approach_angle: {uniform: [-20.0, 20.0]}}
      weights: [0.8, 0.2]
  - name: traffic_2
    control: straight
    speed: {uniform: [20.0, 60.0]}
    a_lat_max_g: 4
    start:
      relative_to: ownship
      t_cpa: {uniform: [1.0, 6.0]}
      d_cpa: {uniform: [-40.0, 40.0]}
      approach_angle: {uniform: [-180.0, 180.0]}
reward:
  r_timeout: -1000.0   # running out of time costs as much as a collision: fleeing is no refuge
observation:
  heading_encoding: sincos
  n_intruders: 3
  speed_scale: 60.0
  length_scale: 377.36
  intruder_features: relative
