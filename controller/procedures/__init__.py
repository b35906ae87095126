"""The bench procedures: the identification and the verification, and the open-loop
experiments they run (docs/physics.md §17).

A procedure is pure: it says which runs it needs and measures what they give. The runs go
through one interface (:mod:`controller.procedures.runs`), which the three places a procedure
runs implement: the batch simulation (:mod:`controller.sim.procedures`), the run engine
(:mod:`controller.rt.experiments`) and the server's queue (:mod:`server.experiment_runs`).
"""
