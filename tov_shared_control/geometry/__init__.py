"""Geometry, the lowest layer: rigid motions (:mod:`.lie`), serial arms from URDF
(:mod:`.kinematics`), the link tree of a URDF (:mod:`.link_tree`), object paths (:mod:`.path`)
and the joint path along a gripper path by continuation (:mod:`.ik`)."""
