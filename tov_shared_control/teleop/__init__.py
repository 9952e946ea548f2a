"""Teleoperation, on :mod:`..grasps`: the haptic master's dynamics and the simulated operators
(:mod:`.master`, :mod:`.regrasp`), the slave's step and guards (:mod:`.slave`), the force cue
(:mod:`.cue`) and what it renders of the gradient (:mod:`.shaping`)."""
