"""Costs of a grasp for the post-grasp motion, on :mod:`..geometry`: TOV ``H`` and its exact
gradient (:mod:`.tov`; :mod:`.redundant` for arms with more than 6 joints), the effort and
collision terms (:mod:`.effort`, :mod:`.collision` on :mod:`.obstacles`), the interface every
term implements (:mod:`.term`) and the registry that combines terms into a cost (:mod:`.registry`)."""
