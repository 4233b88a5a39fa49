"""Delay-free gain design in the convention ``u = K x``: PBH tests, pole placement, LQR, LMI."""
