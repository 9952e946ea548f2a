# The experiments' default scene, chosen by `tov_experiment scene` (experiments/scene_scan.py)
# before any guided trial ran: among the candidates whose three top-grasp paths are feasible (d),
# with T3's H_top/H_best <= 1.15 (b) and T1's ratio between T3's and T2's (c), the one whose T2
# top path passes closest to a singularity (smallest min a(s)).
# Candidate 66: object CoM at (0.550, 0.000, 0.100) m, T2 rotating -90 deg about the base y axis,
# T3 +90 deg about z, the arm's wrist branch wrist_a (solved from the original TOP_GRASP_Q).
# Top grasp: T2 min a 0.042, max cond(J) 107, H_top/H_best 51.2; T1 ratio 1.14; T3 ratio 1.07.
# exp1_start_xi 0: experiment 1 starts at the top grasp, the poor grasp for T2 of criterion (a).
# H_best came from the admissible set of that time, config/objects/box_face_normal.yaml. Re-run
# with the turn about the closing axis (box.yaml), no candidate meets (b): every feasible T3 has
# a turned grasp at least 1.33 times better than its top grasp (docs/experiments/scene_turn/).
name: paper
object_start:
  position: [0.55, 0.0, 0.1]
  orientation: [0.0, 0.0, 0.0, 1.0]
arm_seed_configuration: [0.0, -1.012616, 3.626554, -0.0, 0.527655, 3.141593]
exp1_start_xi: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
trajectories:
  t1:
    frame_id: world
    waypoints:
    - position: [0.55, 0.0, 0.1]
      orientation: [0.0, 0.0, 0.0, 1.0]
    - position: [0.55, 0.35, 0.25]
      orientation: [0.0, 0.0, 0.0, 1.0]
  t2:
    frame_id: world
    waypoints:
    - position: [0.55, 0.0, 0.1]
      orientation: [0.0, 0.0, 0.0, 1.0]
    - position: [0.55, 0.25, 0.25]
      orientation: [0.0, -0.7071067811865475, 0.0, 0.7071067811865476]
  t3:
    frame_id: world
    waypoints:
    - position: [0.55, 0.0, 0.1]
      orientation: [0.0, 0.0, 0.0, 1.0]
    - position: [0.6, 0.25, 0.25]
      orientation: [0.0, 0.0, 0.7071067811865475, 0.7071067811865476]
