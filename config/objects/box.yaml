# Object model of the scenes: the box the arm grasps, and the grasps that hold it.
#   tov_eval --best --object box.yaml --path t2
# Grasps are gripper poses in the object (CoM) frame, gripper z = approach axis, the tool
# point between the fingertips; see tov_shared_control/grasps/grasp_set.py for the exact set
# and grasps/hand.py for the turn about the closing axis. box_face_normal.yaml is the set of
# earlier releases (approach along a face normal only, every roll the opening spans).
box:
  size: [0.06, 0.05, 0.10]        # edge lengths along the box axes x, y, z [m]
  mass: 0.3                       # [kg] (the effort cost); a uniform box unless `inertia` is given
  # inertia: [ixx, iyy, izz]      # principal moments about the CoM in object axes [kg m²]
  com_pose:                       # the CoM (object) frame in the box frame (centre, edge axes)
    position: [0.0, 0.0, 0.0]
    orientation: [0.0, 0.0, 0.0, 1.0]   # x, y, z, w
  support: -z                     # the face it stands on: not graspable, and the hand stays above the table
gripper:
  max_opening: 0.08               # widest span of the fingers [m]
  # The hand behind the fingers. Estimates from the Viper's flange collision box (0.03 x 0.12
  # along gripper x, y; 0.13 from the flange to the tool point), of which the fingers take the
  # last 0.05: the block from the palm back to the flange is 0.08 long.
  finger_length: 0.05             # tool point to the palm along the approach axis [m]
  palm: [0.03, 0.12]              # the hand's extent along gripper x and y [m]
  hand_length: 0.08               # from the palm back to the flange [m]
rotation_length: 0.1              # metres per radian in grasp distances (metric W)
faces:                            # graspable faces by outward normal
  +z:                             # from the top: the scene's top grasp (3 cm above the CoM) is on it
    standoff: [-0.03, -0.01]      # tool point below the face plane [m] (the fingertips reach beside the box)
    margin: 0.01                  # keep the tool point this far inside the face's edges [m]
    roll: {step_deg: 90}          # the fingers close on two parallel faces (along a box edge)
    turn: hand                    # and the hand turns about that closing axis as far as it clears box and table
  +x: {standoff: [-0.03, -0.01], margin: 0.01, roll: {step_deg: 90}, turn: hand}
  -x: {standoff: [-0.03, -0.01], margin: 0.01, roll: {step_deg: 90}, turn: hand}
  +y: {standoff: [-0.03, -0.01], margin: 0.01, roll: {step_deg: 90}, turn: hand}
  -y: {standoff: [-0.03, -0.01], margin: 0.01, roll: {step_deg: 90}, turn: hand}
