"""Time grids and delays measured in samples."""

import numpy as np

#: Relative distance to an integer below which a ratio counts as that integer.
SNAP = 1e-9
#: Most samples a delay or a run may span (beyond it the buffers would not fit in memory).
MAX_SAMPLES = 10 ** 8


def snap(ratio):
    """Round ratios that are within `SNAP` (relative) of an integer onto it."""
    ratio = np.asarray(ratio, dtype=float)
    nearest = np.round(ratio)
    return np.where(np.abs(ratio - nearest) <= SNAP * np.maximum(1.0, np.abs(nearest)), nearest, ratio)


def delay_in_samples(delays, dt, what="delay"):
    """Delays in units of `dt`: ``(tau, whole, frac)`` with ``tau = whole + frac``, ``0 <= frac < 1``.

    A delay within `SNAP` (relative) of a whole number of samples is taken
    as exactly that many, so that ``0.3 / 1e-3`` counts as 300 samples.
    `what` names the delays in the error (``"sensor delay"``, ...).
    """
    tau = snap(np.asarray(delays, dtype=float) / dt)
    if np.any(tau > MAX_SAMPLES):
        i = int(np.argmax(tau))
        raise ValueError(f"{what} {i} ({float(np.asarray(delays)[i]):g}) spans {tau[i]:.3g} samples of dt={dt:g}, more "
                         f"than {MAX_SAMPLES:.0e}: the history would not fit in memory. Use a larger `dt`.")
    whole = np.floor(tau).astype(int)
    return tau, whole, tau - whole


def history_lags(delays, dt):
    """Number of past held samples each channel can reach: ``ceil(D_i / dt)``."""
    return np.ceil(delay_in_samples(delays, dt)[0]).astype(int)


def sample_count(T, dt):
    """Number of steps ``N`` of a run over ``[0, T]``: the last sample is at or before `T`."""
    steps = snap(T / dt)
    if steps > MAX_SAMPLES:
        raise ValueError(f"`T` = {T:g} at `dt` = {dt:g} is {steps:.3g} samples, more than {MAX_SAMPLES:.0e}: the run "
                         "would not fit in memory. Shorten `T` or use a larger `dt` (or simulate in pieces, passing "
                         "the last inputs on as `u_history`).")
    return int(np.floor(steps))
