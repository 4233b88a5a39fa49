"""PI and PID controllers from Skogestad's SIMC rules, as discrete python-control transfer functions."""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING

import numpy as np

from .._validation import positive_scalar

if TYPE_CHECKING:
    import control

__all__ = ["simc_pi", "simc_pid"]


def simc_pi(K: float, tau: float, theta: float, dt: float, *, tau_c: float | None = None) -> control.TransferFunction:
    """A discrete PI controller tuned by Skogestad's SIMC rule for a first-order plant with dead time.

    For the plant ``g(s) = K e^(-theta s) / (tau s + 1)`` the SIMC rule
    (Skogestad, "Simple analytic rules for model reduction and PID
    controller tuning", J. Process Control 13 (2003) 291-309) gives the PI
    controller ``c(s) = Kc (1 + 1 / (tau_I s))`` with

    ``Kc = tau / (K (tau_c + theta))``,   ``tau_I = min(tau, 4 (tau_c + theta))``,

    ``tau_c`` the desired closed-loop time constant (default ``theta``,
    Skogestad's choice for tight control with robustness). An integrating
    plant ``g(s) = K e^(-theta s) / s`` is ``tau = inf`` (``K`` is then the
    slope): ``Kc = 1 / (K (tau_c + theta))``, ``tau_I = 4 (tau_c + theta)``.
    The integral is sampled with the zero-order hold (``1/s`` becomes
    ``dt / (z - 1)``):

    ``C(z) = Kc (1 + dt / (tau_I (z - 1)))``,

    connected as ``u = C(z) (r - y)``.

    Parameters
    ----------
    K : float
        Plant gain (nonzero; negative for a reverse-acting plant), or the
        slope of an integrating plant.
    tau : float
        Plant time constant (> 0), or ``math.inf`` for an integrating plant.
    theta : float
        Dead time (>= 0), in the plant's time unit.
    dt : float
        Sample period.
    tau_c : float, optional
        Desired closed-loop time constant (> 0). Default `theta` (then
        `theta` must be > 0).

    Returns
    -------
    control.TransferFunction
        ``C(z)``, discrete with sample period `dt`.

    Raises
    ------
    ValueError
        `K` zero or not finite, `tau` or `dt` not positive, `theta`
        negative, or no `tau_c` for a plant without dead time.

    Examples
    --------
    >>> import numpy as np, linpred
    >>> C = linpred.simc_pi(2.0, 4.0, 1.0, 0.1)          # Kc = 4 / (2 (1 + 1)) = 1, tau_I = min(4, 8) = 4
    >>> C.dt, np.round(C.num[0][0], 12), C.den[0][0]
    (0.1, array([ 1.   , -0.975]), array([ 1., -1.]))
    """

    return _pi(*_simc(K, tau, theta, dt, tau_c, "tau"), dt)


def _pi(gain: float, tau_i: float, dt: float) -> control.TransferFunction:
    """``Kc (1 + dt / (tau_I (z - 1)))``: the PI with its integral sampled by the zero-order hold."""
    import control

    return control.tf([gain, gain * (dt / tau_i - 1)], [1.0, -1.0], dt)


def _real(value: object) -> bool:
    """Whether `value` is a real number (Python's or NumPy's; not a boolean)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _simc(K: float, tau: float, theta: float, dt: float, tau_c: float | None, name: str) -> tuple[float, float]:
    """SIMC's ``(Kc, tau_I)`` for ``K e^(-theta s) / (tau s + 1)`` (``tau = inf``: integrating), arguments checked."""
    if not _real(K) or not math.isfinite(K) or K == 0:
        raise ValueError(f"`K` must be the plant's gain, a finite nonzero number; found {K!r}.")
    integrating = _real(tau) and tau == math.inf
    if not integrating:
        tau = positive_scalar(tau, name)
    theta = positive_scalar(theta, "theta", allow_zero=True)
    dt = positive_scalar(dt, "dt")
    if tau_c is None:
        if theta == 0:
            raise ValueError("`tau_c` is needed for a plant without dead time (theta = 0): SIMC's default "
                             "tau_c = theta would ask for an infinitely fast loop. Give the closed-loop time constant "
                             "you want.")
        tau_c = theta
    tau_c = positive_scalar(tau_c, "tau_c")
    horizon = tau_c + theta
    gain = 1 / (float(K) * horizon) if integrating else tau / (float(K) * horizon)
    tau_i = 4 * horizon if integrating else min(tau, 4 * horizon)
    return gain, tau_i


def simc_pid(K: float, tau1: float, tau2: float, theta: float, dt: float, *, tau_c: float | None = None,
             filter_ratio: float = 0.1) -> control.TransferFunction:
    """A discrete PID controller by Skogestad's SIMC rule for a second-order plant with dead time.

    For ``g(s) = K e^(-theta s) / ((tau1 s + 1) (tau2 s + 1))``, ``tau1 >= tau2``
    (Skogestad, J. Process Control 13 (2003) 291-309), the series-form PID

    ``c(s) = Kc (1 + 1 / (tau_I s)) (tau_D s + 1)``,
    ``Kc = tau1 / (K (tau_c + theta))``, ``tau_I = min(tau1, 4 (tau_c + theta))``, ``tau_D = tau2``:

    the PI of :func:`simc_pi` for the dominant lag, and a derivative that
    cancels the second lag. ``tau1 = inf`` is the integrating plant with a
    lag, ``K e^(-theta s) / (s (tau2 s + 1))``. The derivative is filtered,
    ``(tau_D s + 1) / (tau_F s + 1)`` with ``tau_F = filter_ratio tau_D``
    (else it is not proper), and sampled with the zero-order hold; the
    integral as in :func:`simc_pi`:

    ``C(z) = Kc (1 + dt / (tau_I (z - 1))) (r + (1 - r) (1 - a) / (z - a))``,
    ``r = tau_D / tau_F``, ``a = e^(-dt / tau_F)``,

    connected as ``u = C(z) (r - y)``.

    Parameters
    ----------
    K : float
        Plant gain (nonzero), or the slope of an integrating plant.
    tau1 : float
        Dominant time constant (> 0), or ``math.inf`` for an integrating plant.
    tau2 : float
        Second time constant (> 0), the derivative time.
    theta : float
        Dead time (>= 0).
    dt : float
        Sample period.
    tau_c : float, optional
        Desired closed-loop time constant (default `theta`).
    filter_ratio : float, optional
        ``tau_F / tau_D`` of the derivative filter (> 0, default 0.1).

    Returns
    -------
    control.TransferFunction
        ``C(z)``, discrete with sample period `dt`.

    Raises
    ------
    ValueError
        As :func:`simc_pi`, and for `tau2` or `filter_ratio` not positive.

    Examples
    --------
    >>> import linpred
    >>> C = linpred.simc_pid(1.0, 4.0, 1.0, 0.5, 0.1)   # tau_c = theta = 0.5: Kc = 4 / (0.5 + 0.5) = 4
    >>> C.dt, round(float(C.num[0][0][0]), 12)           # the leading coefficient: Kc tau_D / tau_F
    (0.1, 40.0)
    """
    import control

    gain, tau_i = _simc(K, tau1, theta, dt, tau_c, "tau1")
    tau_d = positive_scalar(tau2, "tau2")
    tau_f = positive_scalar(filter_ratio, "filter_ratio") * tau_d
    r, a = tau_d / tau_f, float(np.exp(-dt / tau_f))
    lead = control.tf([r, -r * a + (1 - r) * (1 - a)], [1.0, -a], dt)
    return _pi(gain, tau_i, dt) * lead
