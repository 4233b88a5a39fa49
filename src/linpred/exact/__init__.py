"""The exact sampled loop: one description of a linear controller and the loop built from it."""
