# Candidate grasps of the default scene's object for trajectory T2 on the Viper s850:
#   tov_eval --path t2 --grasps viper_t2_candidates.yaml
# Each candidate is the arm configuration q (joint_1 ... joint_6, rad) holding the object at
# the start of the path; the grasp is the gripper pose there relative to the object.
# The tilted grasps turn the top grasp (approach down, 3 cm above the CoM) by the given angle
# about the object's x or y axis through the CoM. Rotating about the approach axis (yaw) only
# turns joint 6 and leaves H unchanged.
- name: top
  q: [-0.463648, -1.208687, 3.943448, 0.0, 0.406832, 2.677945]
- name: top_yaw_90
  q: [-0.463648, -1.208687, 3.943448, 0.0, 0.406832, 1.107149]
- name: tilt_x_+30
  q: [-0.674741, -1.009885, 3.744135, 0.554888, 0.834672, 2.001427]
- name: tilt_x_-30
  q: [-0.197396, -1.186835, 4.054525, -1.292936, 0.535005, 4.165265]
- name: tilt_y_+15
  q: [-0.408423, -1.082321, 3.773658, -0.16068, 0.697756, 2.86922]
- name: tilt_y_-15
  q: [-0.534503, -1.290238, 4.101375, 0.908796, 0.167943, 1.720244]
- name: tilt_y_+30
  q: [-0.367174, -0.930827, 3.600833, -0.218285, 0.977029, 2.943538]
- name: side_back
  q: [-0.302885, -0.277963, 3.007902, -0.328622, 1.96266, 3.012095]
