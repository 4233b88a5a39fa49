"""Predictor kernels and sampled-data simulation: the time grid and its switching schedule, the input
history buffer, the controllers and the one ``simulate``."""
