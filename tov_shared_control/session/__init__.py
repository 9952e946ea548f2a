"""The session, on :mod:`..nodes`: ``tov_session`` (configuration, node processes, start-up and
run phase), the recorder and its bag, the bag check, the analysis and plots, ``tov_replay``
(:mod:`.playback`, the cue re-run :mod:`.rerun`) and the transform tree derived into bags."""
