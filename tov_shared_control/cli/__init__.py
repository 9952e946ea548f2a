"""Tools, on every layer below: ``tov_eval`` (:mod:`.eval`) and ``tov_bench`` (:mod:`.bench`,
with the session benchmark and the soak run)."""
