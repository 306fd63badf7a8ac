# random_encounters: a generalisation test set for a policy trained on the paper's narrow
# encounter model. The ownship is the paper's; one straight-flying intruder is placed by the
# encounter it makes with the ownship's nominal straight track: any approach angle, a miss
# distance from 0 to 40 m on either side and a time to closest approach (CPA) from 1 to 6 s.
# Draws that would start the intruder outside the airspace are redrawn (docs/scenarios.md,
# "Relative starts"), so the airspace shapes what is drawn: the ownship starts at the West edge,
# so intruders come from ahead and from either side (bearings up to about 120 deg off the nose),
# never from behind; crossing and head-on geometries have times to CPA up to 3-4 s, and the
# longest ones come from shallow approach angles (tracks that converge slowly).
# Airspace, observation and reward are the paper's, so a paper-trained policy sees the same
# observation features and scaling.
# Format: docs/scenarios.md.
version: 1
name: random_encounters
description: Intruders from ahead and either side, with a spread of miss distances and times to CPA.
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
      relative_to: ownship
      t_cpa: {uniform: [1.0, 6.0]}             # s
      d_cpa: {uniform: [-40.0, 40.0]}          # m, signed (eq. 14's sign, from the ownship)
      approach_angle: {uniform: [-180.0, 180.0]}   # deg: intruder heading minus ownship heading
