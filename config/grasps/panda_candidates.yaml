# Candidate grasps of the default scene's object for the Franka Panda (config/robots/panda.urdf):
#   tov_eval --urdf panda --path t2 --grasps panda_candidates.yaml
# Each candidate is the arm configuration q (panda_joint1 ... panda_joint7, rad) holding the
# object at the start of the paths T1-T3 (object CoM at (0.40, -0.20, 0.10) m, base frame).
# top: the top grasp (approach down, 3 cm above the CoM, gripper x along the object's x),
# reached by minimum-norm Gauss-Newton from Franka's "ready" configuration
# (0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4). T1-T3 are all within the Panda's reach from it.
- name: top
  q: [-0.047335, 0.085913, -0.405612, -2.577023, 0.072457, 2.65491, 0.269721]
