"""Analyses of the exact sampled loop: stability, margins, maps, worst-case decay, norms, periodic delays."""
