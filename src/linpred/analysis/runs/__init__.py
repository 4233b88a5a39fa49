"""Analyses of measured runs: the decay of a simulation and its certificate."""
