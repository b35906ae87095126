"""Post-run analysis: load-emulation error mu, tracking, windows, energy, the run summary.

Model validation replays on the simulator, so it is ``controller.sim.validation``."""
