"""Analyses of the continuous delay equation: characteristic roots and the delay margin."""
