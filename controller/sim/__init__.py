"""Batch simulation of the whole bench over a cycle: the same controller step as real time;
model validation (Section 6.2, ``controller.sim.validation``) replays recorded drive torques
on it."""

from controller.sim.run import SimRun, simulate

__all__ = ["SimRun", "simulate"]
