"""Reports of a run: figures (:mod:`.plots`), simulation files (:mod:`.outputs`), synthesis files
(:mod:`.synthesis`, :mod:`.synthesis_md`) and the comparison with the paper (:mod:`.paper`).

A leaf of the package: it imports the core (trajectories, problems), the core never imports it.
"""
