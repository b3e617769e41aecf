# An example Panda path (4 waypoints, rad) for the picture in the README: `totp_plot` / `totp_retime`.
joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
points:
  - [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]
  - [0.9, 0.5, -0.3, -1.6, 0.4, 2.3, 0.2]
  - [1.6, 0.9, 0.2, -1.2, -0.3, 1.9, 1.2]
  - [0.6, 0.2, 0.1, -2.0, 0.2, 2.6, -0.4]
