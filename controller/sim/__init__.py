"""Batch simulation of the whole bench over a cycle: the same controller step as real time."""

from controller.sim.run import SimRun, simulate

__all__ = ["SimRun", "simulate"]
