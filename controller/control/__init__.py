"""Dynamometer control laws at the bench's sample rate (500 Hz): speed tracking and IMD."""
