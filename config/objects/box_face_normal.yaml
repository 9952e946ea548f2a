# Object model of earlier releases: the box, with the grasps that approach along a face normal.
# Use it to reproduce runs made before the turn about the closing axis (box.yaml); it is the
# new set with the turn fixed at zero and every roll the opening spans (also across the edges).
# See tov_shared_control/grasps/grasp_set.py for the exact set.
box:
  size: [0.06, 0.05, 0.10]        # edge lengths along the box axes x, y, z [m]
  mass: 0.3                       # [kg] (the effort cost); a uniform box unless `inertia` is given
  # inertia: [ixx, iyy, izz]      # principal moments about the CoM in object axes [kg m²]
  com_pose:                       # the CoM (object) frame in the box frame (centre, edge axes)
    position: [0.0, 0.0, 0.0]
    orientation: [0.0, 0.0, 0.0, 1.0]   # x, y, z, w
gripper:
  max_opening: 0.08               # widest span of the fingers [m]
rotation_length: 0.1              # metres per radian in grasp distances (metric W)
faces:                            # graspable faces by outward normal; the bottom (-z) rests on the table
  +z:                             # from the top: the scene's top grasp (3 cm above the CoM) is on it
    standoff: [-0.03, -0.01]      # tool point below the face plane [m] (the fingertips reach beside the box)
    margin: 0.01                  # keep the tool point this far inside the face's edges [m]
    roll: free                    # any roll whose opening spans the face (0.06 x 0.05: all of them)
  +x: {standoff: [-0.03, -0.01], margin: 0.01, roll: free}
  -x: {standoff: [-0.03, -0.01], margin: 0.01, roll: free}
  +y: {standoff: [-0.03, -0.01], margin: 0.01, roll: free}
  -y: {standoff: [-0.03, -0.01], margin: 0.01, roll: free}
