"""The result of a closed-loop simulation, shared by the linear and nonlinear simulators."""

import numpy as np

from .._validation import read_only

__all__ = ["SimulationResult"]

STATUSES = ("success", "diverged")


class SimulationResult:
    """One closed-loop run; every array is read-only and indexed ``(signal, time)``.

    Built by the simulators; each parameter is kept as an attribute of the
    same name.

    Parameters
    ----------
    t : numpy.ndarray, shape (N + 1,)
        Sample times ``t_k = k dt``.
    x : numpy.ndarray, shape (n, N + 1)
        State at the samples.
    u : numpy.ndarray, shape (m, N + 1)
        ``u[:, k]`` is computed at ``t_k`` and held on ``[t_k, t_k + dt)``; it
        reaches the plant through channel ``i`` at ``t_k + D_i``.
    u_past : numpy.ndarray, shape (m, L)
        Held inputs before ``t = 0``, chronological: column ``-1`` is held on
        ``[-dt, 0)``. Enough columns to cover the plant's longest delay.
    predictions : numpy.ndarray, shape (m, n, N + 1), callable or None
        ``predictions[i, :, k] = P_i(t_k)`` when the controller predicts, else
        None. A callable is evaluated on first access: the linear simulator
        recomputes the predictions from the recorded data with the same
        linear map the controller applied, so a run costs nothing extra
        unless they are read.
    dt : float
        Sample period.
    delays : numpy.ndarray, shape (m,)
        Delays of the simulated plant.
    status : str
        ``"success"``, or ``"diverged"`` when the run stopped early because the
        state or an input left the floating-point range; then the arrays end
        at the last finite sample.
    message : str
        Human-readable account of `status`.
    system : DelaySystem or NonlinearDelaySystem
        The simulated plant.
    controller : object
        The controller that closed the loop.

    Examples
    --------
    >>> import linpred
    >>> sys = linpred.DelaySystem([[0.0]], [[1.0]], [0.2])
    >>> run = linpred.simulate(sys, linpred.PredictorFeedback(sys, [[-1.0]], 0.1), [1.0], T=0.3, dt=0.1)
    >>> run.t
    array([0. , 0.1, 0.2, 0.3])
    >>> bool(run.predictions[0, 0, 0] == run.x[0, 2])  # P(0) = x(D)
    True
    >>> run.status
    'success'
    """

    def __init__(self, t, x, u, *, dt, delays, u_past, predictions=None, status="success", message="",
                 system=None, controller=None):
        if status not in STATUSES:
            raise ValueError(f"`status` must be one of {STATUSES}; found {status!r}.")
        self.t, self.x, self.u, self.u_past = (read_only(np.asarray(a, dtype=float)) for a in (t, x, u, u_past))
        self.delays = read_only(np.asarray(delays, dtype=float))
        self.dt, self.status, self.message = float(dt), status, message
        self._predictions = predictions
        self.system, self.controller = system, controller

    @property
    def predictions(self):
        if callable(self._predictions):
            self._predictions = read_only(self._predictions())
        return self._predictions

    @property
    def success(self):
        """Whether the run reached the final time."""
        return self.status == "success"

    def to_timeresponse(self):
        """The run as a :class:`control.TimeResponseData` (outputs are the states).

        Returns
        -------
        control.TimeResponseData

        Examples
        --------
        >>> import linpred
        >>> sys = linpred.DelaySystem([[-1.0]], [[1.0]], [0.5])
        >>> run = linpred.simulate(sys, linpred.NominalFeedback([[0.0]]), [1.0], T=1.0, dt=0.5)
        >>> run.to_timeresponse().states.shape
        (1, 3)
        """
        import control

        n, m = self.x.shape[0], self.u.shape[0]
        return control.TimeResponseData(
            self.t, self.x, states=self.x, inputs=self.u, issiso=False,
            output_labels=[f"x[{i}]" for i in range(n)], state_labels=[f"x[{i}]" for i in range(n)],
            input_labels=[f"u[{i}]" for i in range(m)], title="linpred closed loop",
            success=self.success, message=self.message or None,
        )

    def __repr__(self):
        return (f"SimulationResult(n={self.x.shape[0]}, m={self.u.shape[0]}, steps={self.t.size - 1}, "
                f"dt={self.dt:g}, status={self.status!r})")
