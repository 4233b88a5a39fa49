"""The linear form of a sampled controller: the one description the exact loop analysis reads.

Every linear sampled controller, whatever its structure (a predictor, an
observer, a PI from python-control, a Smith predictor, an integral
predictor), is at each sample ``t_k``

    u_k      = C_xi xi_k + D_w w_k + D_r r_k + sum_{l=1}^{L} H_l u_{k-l}
    xi_{k+1} = A_xi xi_k + B_w w_k + B_r r_k + sum_{l=0}^{L} G_l u_{k-l}

with ``xi_k`` its internal state (dimension ``q >= 0``), ``w_k`` what it
measures (the plant's state ``x_k``, or its delayed outputs ``y_k``),
``r_k`` the reference (``p_r >= 0`` signals) and ``u_{k-l}`` its own past
inputs, as held by the actuators. The state update may read the input
``u_k`` it has just computed (``G_0``); the input itself never reads
``u_k`` (``H`` starts at lag 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validation import positive_scalar, read_only, real_array, shown

__all__ = ["LinearForm", "MEASURED"]

#: What a controller's ``w_k`` is: the plant's state or its (delayed) outputs.
MEASURED = ("state", "output")


@dataclass(frozen=True, eq=False)
class LinearForm:
    """A linear sampled controller as matrices: its internal state, what it measures, its past inputs.

    ``u_k = C_xi xi_k + D_w w_k + D_r r_k + sum_{l>=1} H[l] u_{k-l}`` and
    ``xi_{k+1} = A_xi xi_k + B_w w_k + B_r r_k + sum_{l>=0} G[l] u_{k-l}``,
    with ``w_k`` the state ``x_k`` (``measures="state"``) or the measured
    outputs ``y_k`` (``measures="output"``). Build one with
    :meth:`LinearForm.build`, which checks every shape and fills what is
    not given with zeros.

    Attributes
    ----------
    dt : float
        Sample period.
    measures : {"state", "output"}
        What ``w_k`` is.
    A_xi : numpy.ndarray, shape (q, q)
    B_w : numpy.ndarray, shape (q, p_w)
    B_r : numpy.ndarray, shape (q, p_r)
    G : numpy.ndarray, shape (L + 1, q, m)
        ``G[l]`` multiplies ``u_{k-l}``; ``G[0]`` the input just computed.
    C_xi : numpy.ndarray, shape (m, q)
    D_w : numpy.ndarray, shape (m, p_w)
    D_r : numpy.ndarray, shape (m, p_r)
    H : numpy.ndarray, shape (L + 1, m, m)
        ``H[l]`` multiplies ``u_{k-l}``; ``H[0]`` is zero.

    Examples
    --------
    A PI controller ``u_k = xi_k + 2 (r_k - x_k)``, ``xi_{k+1} = xi_k + 0.1 (r_k - x_k)``:

    >>> from linpred.exact.form import LinearForm
    >>> form = LinearForm.build(0.1, A_xi=[[1.0]], B_w=[[-0.1]], B_r=[[0.1]], C_xi=[[1.0]],
    ...                         D_w=[[-2.0]], D_r=[[2.0]])
    >>> form.q, form.m, form.p_w, form.p_r, form.history_length
    (1, 1, 1, 1, 0)
    """

    dt: float
    measures: Literal["state", "output"]
    A_xi: NDArray[np.float64]
    B_w: NDArray[np.float64]
    B_r: NDArray[np.float64]
    G: NDArray[np.float64]
    C_xi: NDArray[np.float64]
    D_w: NDArray[np.float64]
    D_r: NDArray[np.float64]
    H: NDArray[np.float64]

    @property
    def q(self) -> int:
        """Dimension of the internal state ``xi``."""
        return int(self.A_xi.shape[0])

    @property
    def m(self) -> int:
        """Number of input channels."""
        return int(self.D_w.shape[0])

    @property
    def p_w(self) -> int:
        """Number of measured signals (``n`` for the state, ``p`` for outputs)."""
        return int(self.D_w.shape[1])

    @property
    def p_r(self) -> int:
        """Number of reference signals."""
        return int(self.D_r.shape[1])

    @property
    def history_length(self) -> int:
        """Deepest past input read, ``L``."""
        return int(self.H.shape[0]) - 1

    @classmethod
    def build(cls, dt: float, *, D_w: ArrayLike, measures: Literal["state", "output"] = "state",
              A_xi: ArrayLike | None = None, B_w: ArrayLike | None = None, B_r: ArrayLike | None = None,
              G: ArrayLike | None = None, C_xi: ArrayLike | None = None, D_r: ArrayLike | None = None,
              H: ArrayLike | None = None) -> LinearForm:
        """A checked form; the parts not given are zero (``q = 0``, no reference, no past inputs read).

        Parameters
        ----------
        dt : float
            Sample period, > 0.
        D_w : array_like, shape (m, p_w)
            The direct term from the measurement; fixes ``m`` and ``p_w``.
        measures : {"state", "output"}
        A_xi, B_w, B_r, G, C_xi, D_r, H : array_like, optional
            As in the class; ``G`` and ``H`` of shape ``(L + 1, ., m)``.

        Returns
        -------
        LinearForm
        """
        dt = positive_scalar(dt, "dt")
        if measures not in MEASURED:
            raise ValueError(f"`measures` must be one of {MEASURED}; found {shown(measures)}.")
        D_w = real_array(D_w, "D_w", (None, None), fix="D_w is (m, p_w): one row per input channel.")
        m, p_w = D_w.shape
        q = 0 if A_xi is None else np.shape(A_xi)[0]
        given_r = D_r if D_r is not None else B_r
        p_r = 0 if given_r is None else int(np.shape(given_r)[-1])
        L = max(0 if H is None else np.shape(H)[0] - 1, 0 if G is None else np.shape(G)[0] - 1)

        def part(value: ArrayLike | None, name: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
            if value is None:
                return read_only(np.zeros(shape))
            return read_only(real_array(value, name, shape).copy())

        def lagged(value: ArrayLike | None, name: str, rows: int) -> NDArray[np.float64]:
            array = np.zeros((L + 1, rows, m))
            if value is not None:
                given = real_array(value, name, (None, rows, m), fix=f"{name}[l] multiplies u_(k-l).")
                array[:given.shape[0]] = given
            return read_only(array)

        H_full = lagged(H, "H", m)
        if np.any(H_full[0] != 0):
            raise ValueError("`H[0]` must be zero: the input u_k cannot depend on itself; put the lags from 1 on "
                             "in H[1], H[2], ...")
        return cls(dt, measures, part(A_xi, "A_xi", (q, q)), part(B_w, "B_w", (q, p_w)),
                   part(B_r, "B_r", (q, p_r)), lagged(G, "G", q), part(C_xi, "C_xi", (m, q)),
                   read_only(D_w.copy()), part(D_r, "D_r", (m, p_r)), H_full)
