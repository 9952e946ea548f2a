# The paper's trajectory T1: pure translation, 35 cm along y and 15 cm along z.
# Robot base frame; the object (CoM) starts on the table at (0.40, -0.20, 0.10) m.
frame_id: world
waypoints:
  - position: [0.4000, -0.2000, 0.1000]
    orientation: [0.0000000, 0.0000000, 0.0000000, 1.0000000]
  - position: [0.4000, 0.1500, 0.2500]
    orientation: [0.0000000, 0.0000000, 0.0000000, 1.0000000]
