# The paper's trajectory T2: 25 cm along y, 15 cm along z and 90 deg about the base y axis through the object CoG.
# Robot base frame; the object (CoM) starts on the table at (0.40, -0.20, 0.10) m.
frame_id: world
waypoints:
  - position: [0.4000, -0.2000, 0.1000]
    orientation: [0.0000000, 0.0000000, 0.0000000, 1.0000000]
  - position: [0.4000, 0.0500, 0.2500]
    orientation: [0.0000000, 0.7071068, 0.0000000, 0.7071068]
