"""Grasps, on :mod:`..costs`: the admissible grasps of an object and the projection of a
gradient onto them (:mod:`.grasp_set`), the global suggestion (:mod:`.suggestion`) and the
scenes that fix the object's start and the arm's seed (:mod:`.scene`)."""
