"""Where the delayed held inputs switch, and which held sample each channel reads in between.

Inputs are computed at the samples ``t_k = k dt`` and held for one period.
Channel ``j``, with delay ``D_j = (d_j + r_j) dt`` (``0 <= r_j < 1``),
switches at the instants ``t_k + r_j dt``. Within a sample period the
switches of all channels fall at the same fractions ``R_0 = 0 < R_1 < ... <
1`` of the period, so both the plant step ``[t_k, t_{k+1}]`` and the
prediction horizon ``y in [0, D_max]`` split into pieces ``(q, s)`` starting
at ``(q + R_s) dt``, on which every held input is constant. Pieces are
indexed by integers so that no switch instant is found by comparing floats.

On piece ``(q, s)`` (relative to sample ``k``) channel ``j`` reads the held
sample ``u_{k-l}`` with ``l = d_j - q + [r_j > R_s]``: for the plant
``q = 0`` (``l = 0`` is the input just computed), for the predictor
``l >= 1`` until the piece reaches ``y = D_j``, after which the channel's
input is the law itself.

Held samples are addressed in a flat list ``src`` whose entry ``l m + j`` is
``u_{k-l}[j]``: the ``m`` entries of ``u_k`` followed by the rows of
:meth:`InputHistory.window`.
"""

import numpy as np

from ._sampling import SNAP, delay_in_samples

__all__ = ["SwitchGrid"]


class SwitchGrid:
    """The switch fractions of a set of delays at a sample period `dt`.

    Attributes
    ----------
    fractions : tuple of float
        ``R_0 = 0 < ... < R_S``, then 1.0: the pieces of a period are
        ``[R_s, R_{s+1}]``.
    whole : numpy.ndarray of int
        ``d_j``, whole samples of each delay.
    slot : numpy.ndarray of int
        Index ``s`` with ``R_s = r_j`` for each channel.
    history_length : int
        Oldest held sample any piece reads: ``max_j ceil(D_j / dt)``.
    """

    def __init__(self, delays, dt):
        _, whole, frac = delay_in_samples(delays, dt)
        fractions = [0.0]
        for r in np.sort(frac):
            if r - fractions[-1] > SNAP:
                fractions.append(float(r))
        self.fractions = tuple(fractions) + (1.0,)
        self.whole = whole
        self.slot = np.array([int(np.argmin(np.abs(np.array(fractions) - r))) for r in frac], dtype=int)
        self.dt, self.m = float(dt), len(whole)
        self.history_length = int(max(d + (s > 0) for d, s in zip(whole, self.slot)))

    def lag(self, j, q, s):
        """Held sample ``u_{k-lag}`` that channel `j` reads on piece ``(q, s)``."""
        return int(self.whole[j] - q + (self.slot[j] > s))

    def reached(self, j, q, s):
        """Whether piece ``(q, s)`` starts at or after ``y = D_j`` (the channel's input is then its law)."""
        return (q, s) >= (int(self.whole[j]), int(self.slot[j]))

    def step_pieces(self):
        """The pieces of one plant step: ``(offset, length, src indices)``, times in seconds."""
        R, m = self.fractions, self.m
        return [(R[s] * self.dt, (R[s + 1] - R[s]) * self.dt,
                 tuple(self.lag(j, 0, s) * m + j for j in range(m)))
                for s in range(len(R) - 1)]

    def horizon_pieces(self):
        """The pieces of the prediction horizon ``[0, D_max]``.

        Returns
        -------
        list of (float, float, tuple of int, tuple of int, tuple of int)
            Per piece: start ``y`` and length (seconds), `src` indices of the
            held inputs (``j`` for a channel driven by its law), the channels
            driven by their law, and the channels whose prediction ``P_j =
            p(y)`` is taken at the start of the piece.
        list of int
            Channels whose prediction is taken at the end of the horizon.
        """
        R, m = self.fractions, self.m
        end = max(zip(self.whole.tolist(), self.slot.tolist()))
        pieces, q, s = [], 0, 0
        while (q, s) < end:
            laws = tuple(j for j in range(m) if self.reached(j, q, s))
            take = tuple(j if j in laws else self.lag(j, q, s) * m + j for j in range(m))
            marks = tuple(j for j in range(m) if (q, s) == (self.whole[j], self.slot[j]))
            pieces.append(((q + R[s]) * self.dt, (R[s + 1] - R[s]) * self.dt, take, laws, marks))
            q, s = (q, s + 1) if s + 2 < len(R) else (q + 1, 0)
        final = [j for j in range(m) if (int(self.whole[j]), int(self.slot[j])) == end]
        return pieces, final
