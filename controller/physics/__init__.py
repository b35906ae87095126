"""Vehicle and bench physics: pure functions, SI units, every quantity at the drive-wheel shaft."""
