"""Experiments, on every layer below: ``tov_experiment`` (:mod:`.cli`), the paper's experiments
and ours, their trials, simulation, reports, tables and figures."""
