"""Reports of a run: figures (:mod:`.plots`) and result files (:mod:`.outputs`).

A leaf of the package: it imports the core (trajectories, problems), the core never imports it.
"""
