"""Post-run analysis: load-emulation error mu, tracking, windows, model validation, energy."""
