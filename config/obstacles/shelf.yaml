# A shelf compartment around the end of the paper's trajectory T1 (world = robot base frame).
# T1 moves the object from (0.40, -0.20, 0.10) to (0.40, 0.15, 0.25): into the compartment
# through its open front (x = 0.30) and open left side (y = 0.05). The compartment is 0.32 m deep
# (x 0.30 ... 0.62), 0.40 m wide (y 0.05 ... 0.45) and its top board lies 0.30 m above the
# object's final CoM (a common shelf spacing); boards are 2 cm thick. The dimensions were fixed
# from this description, before any cost was computed in the scene.
# Format: docs/design.md §10 (shapes are centred on their pose; a box spans ±size/2).
frame_id: world
obstacles:
  - name: shelf_top
    shape: box
    size: [0.32, 0.40, 0.02]
    pose:
      position: [0.46, 0.25, 0.56]
      orientation: [0.0, 0.0, 0.0, 1.0]
  - name: shelf_back
    shape: box
    size: [0.02, 0.40, 0.57]
    pose:
      position: [0.63, 0.25, 0.285]
      orientation: [0.0, 0.0, 0.0, 1.0]
  - name: shelf_side
    shape: box
    size: [0.32, 0.02, 0.57]
    pose:
      position: [0.46, 0.46, 0.285]
      orientation: [0.0, 0.0, 0.0, 1.0]
