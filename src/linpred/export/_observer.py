"""The observer-based controller as C code: its estimate, its rings, and one sample of its loop.

:class:`~linpred.ObserverPredictorFeedback` keeps ``xi_k``, the estimate of
``x(t_k - Dy)``, and per sample computes (exactly as ``controller.step``)::

    u_k      = W_u  z_k                          z_k = [xi_k; u_{k-1}; ...; u_{k-L}]
    xi_{k+1} = W_xi z_k + L y_k + B_0 u_k        (B_0 = observer_input, zero unless a delay is below dt)

then pushes ``u_k``. Both maps read the same past inputs, so one
:class:`~._plan.Plan` of the stacked ``[W_u; W_xi]`` gives the rings (per
channel the deepest lag either map reads) and the weights; ``L`` and ``B_0``
are stored band by band beside them.

The rounding bound is Higham's, as for the state-feedback export, one step
from the code's own state: ``|u_i - u_i^exact| <= beta_i ||z_k||_inf`` and
``|xi_{k+1,i} - exact| <= eta_i ||[z_k; y_k]||_inf``. The double maps' own
error enters as for the predictor's ``rounding_bound`` (first order, a factor
2 to spare): ``||K_i||_1`` times the predictor's bound for ``u``, and
``eps (w + s + p) (|F, Lambda| + |L| |C_eff, W_z|)_i`` summed for the
observer, with ``w = n + L m`` and ``s = ||A||_1 (dt + Dy)`` the size of the
exponents it is built from (one sample, and the measurement horizon).
"""

import textwrap
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._version import __version__
from ..linear.kernels import held_flow
from ..linear.observer import ObserverPredictorFeedback
from ..linear.system import DelaySystem
from ..loop.schedule import Schedule
from . import _checks, _plan, _templates
from ._results import ObserverCExport
from ._emit import (_comment_block, _construction, _matrix, _refuse_float, _stability,
                _stability_paragraph, _up, _write)

__all__ = ["export_observer"]


@dataclass(frozen=True)
class _Bands:
    """The nonzero band of each row of a small matrix (``L`` or ``B_0``), stored back to back."""

    rows: tuple[tuple[int, int, int, int], ...]  # (row, first column, count, offset)
    weights: NDArray[np.float64]

    @classmethod
    def of(cls, matrix: NDArray[np.float64]) -> "_Bands":
        rows: list[tuple[int, int, int, int]] = []
        weights: list[float] = []
        for i, values in enumerate(matrix):
            band = _plan._band(values)
            if band is not None:
                rows.append((i, band[0], band[1], len(weights)))
                weights.extend(values[band[0]:band[0] + band[1]])
        return cls(tuple(rows), np.array(weights, dtype=float))

    def terms(self, size: int) -> NDArray[np.int_]:
        terms = np.zeros(size, dtype=int)
        for row, _, count, _ in self.rows:
            terms[row] += count
        return terms


def _observer_construction(controller: ObserverPredictorFeedback) -> NDArray[np.float64]:
    """Per row of ``W_xi``, the error of the double-precision observer map itself (the module notes)."""
    model, dt, lag, length = controller.model, controller.dt, controller.observer_delay, controller.history_length
    schedule = Schedule(model.delays + lag, dt)  # the predictor's model: the input delays seen from x(t - Dy)
    measured = np.vstack([model.C[j] @ held_flow(model.A, model.B, schedule, (lag - model.output_delays[j]) / dt,
                                                 length) for j in range(controller.p)])
    gain = np.asarray(controller.observer_gain)
    step = controller.observer_kernel + gain @ measured  # [F, Lambda_1, ...]: W_xi before the correction
    size = np.abs(step).sum(axis=1) + (np.abs(gain) @ np.abs(measured)).sum(axis=1)
    exponent = np.linalg.norm(model.A, 1) * (dt + lag)
    width = controller.n + length * controller.m
    return np.finfo(float).eps * (width + exponent + controller.p) * size


def _bounds(controller: ObserverPredictorFeedback, layout_plan: _plan.Plan, gain: _Bands, feed: _Bands,
            dtype: str) -> tuple[NDArray[np.float64], ...]:
    """``(beta, norm_u, eta, norm_xi)``: the bounds of ``u_k`` and of the next estimate (module notes)."""
    n, m = controller.n, controller.m
    stacked = np.vstack([controller.control_kernel, controller.observer_kernel])
    construction = np.concatenate([_construction(controller.predictor), _observer_construction(controller)])
    bound, norms = _plan.rounding_bound(stacked, layout_plan, construction, dtype)
    beta, norm_u = bound[:m], norms[:m]
    real = _plan.PRECISIONS[dtype][0]
    L, B0 = np.abs(controller.observer_gain).sum(axis=1), np.abs(controller.observer_input).sum(axis=1)
    terms = layout_plan.terms[m:] + gain.terms(n) + feed.terms(n)
    eta, norm_xi = _plan.next_state_bound(terms, norms[m:] + L, B0, beta, norm_u, construction[m:], dtype)
    with np.errstate(over="ignore"):  # an entry beyond the range rounds to infinity: that is the finding
        overflow = np.isinf(bound[m:]) | np.any(np.isinf(controller.observer_gain.astype(real)), axis=1) | np.any(
            np.isinf(controller.observer_input.astype(real)), axis=1)
    return beta, norm_u, np.where(overflow, np.inf, eta), norm_xi


HEADER = """\
{comment}
#ifndef {G}_H
#define {G}_H

#ifdef __cplusplus
extern "C" {{
#endif

#define {G}_N {n}  /* states: the estimate xi_k has N entries */
#define {G}_M {m}  /* input channels u_k */
#define {G}_P {p}  /* measured outputs y_k */
#define {G}_HISTORY {length}  /* lags per channel in the u_past array of {name}_load_history */
#define {G}_HELD {held}  /* past inputs the state keeps, all channels */
#define {G}_DT {dt}  /* sample period [s] */
#define {G}_OUTPUT_DELAY {lag}  /* the estimate xi_k is of x(t_k - OUTPUT_DELAY) [s] */

typedef {real} {name}_real;

/* The controller's memory: the estimate, and the past inputs its maps read, channel by channel. */
typedef struct {{
    {real} xi[{G}_N];  /* xi_k, the estimate of x(t_k - {G}_OUTPUT_DELAY) */
{rings}}} {name}_state;

/* Zero history and zero estimate. */
void {name}_init({name}_state *s);

/* Load the inputs held before the first sample. u_past is the row-major (M, HISTORY) array in lag
 * order: u_past[j * {G}_HISTORY + l - 1] is u_{{-l}} of channel j (InputHistory.window() in linpred). */
void {name}_load_history({name}_state *s, const {real} *u_past);

/* Set the estimate xi_0 of x(-{G}_OUTPUT_DELAY) (length N; the estimate= of new_history in linpred). */
void {name}_load_estimate({name}_state *s, const {real} *xi);

/* Read the current estimate xi_k (length N). */
void {name}_estimate(const {name}_state *s, {real} *xi);

/* One sample: u = u_k (length M) from the estimate and the held inputs; then the measurement
 * y = y_k (length P, y_j = c_j^T x(t_k - Dy_j)) corrects the estimate, which moves to xi_(k+1),
 * and u_k is pushed into the history (as controller.step). */
void {name}_step({name}_state *s, const {real} *y, {real} *u);

#ifdef __cplusplus
}}
#endif

#endif /* {G}_H */
"""

SOURCE = """\
/* {name}.c: generated by linpred {version}; see {name}.h for the controller, its sizes and its accuracy. */
#include "{name}.h"
{weights}{helpers}
void {name}_init({name}_state *s)
{{
    unsigned int n;
{init}    for (n = 0; n < {G}_N; ++n) {{
        s->xi[n] = 0;
    }}
}}

void {name}_load_history({name}_state *s, const {real} *u_past)
{{
{load}}}

void {name}_load_estimate({name}_state *s, const {real} *xi)
{{
    unsigned int i;
    for (i = 0; i < {G}_N; ++i) {{
        s->xi[i] = xi[i];
    }}
}}

void {name}_estimate(const {name}_state *s, {real} *xi)
{{
    unsigned int i;
    for (i = 0; i < {G}_N; ++i) {{
        xi[i] = s->xi[i];
    }}
}}

void {name}_step({name}_state *s, const {real} *y, {real} *u)
{{
    {real} v[{G}_M];  /* u_k */
    {real} e[{G}_N];  /* xi_(k+1), kept apart until u_k and every entry are computed */
    unsigned int i;
{step}}}
"""


def _band_array(name: str, what: str, bands: _Bands, real: str, dtype: str) -> str:
    if not bands.weights.size:
        return ""
    values = ", ".join(_templates.literal(v, dtype) for v in bands.weights)
    body = textwrap.fill(values, 100, initial_indent="    ", subsequent_indent="    ")
    return (f"\n/* {what}, row by row, nonzero bands only. */\n"
            f"static const {real} {name}[{bands.weights.size}] = {{\n{body}\n}};\n")


def _source(name: str, guard: str, layout_plan: _plan.Plan, gain: _Bands, feed: _Bands, real: str, dtype: str) -> str:
    n, m = layout_plan.n, layout_plan.m
    outputs = [f"u[{i}]" for i in range(m)] + [f"xi_(k+1)[{i}]" for i in range(n)]
    weights = _templates.weights_text(name, layout_plan, real, dtype, outputs, state="xi")
    weights += _band_array(f"{name}_gain", "The observer gain L", gain, real, dtype)
    weights += _band_array(f"{name}_feed", "B_0, the weight of u_k in the observer's step", feed, real, dtype)
    helpers = _templates.helpers_text(name, layout_plan, real)
    if not layout_plan.segments and (gain.rows or feed.rows):
        helpers = _templates.DOT.substitute(name=name, real=real) + helpers
    if layout_plan.held:
        init, load, push = _templates.history_text(guard, layout_plan)
    else:
        init, load, push = "", "    (void)s;\n    (void)u_past;  /* the maps read no past input */\n", ""
    rows: list[list[str]] = [[] for _ in range(n)]
    for bands, array, data in ((gain, f"{name}_gain", "y"), (feed, f"{name}_feed", "v")):
        for row, first, count, offset in bands.rows:
            rows[row].append(f"{name}_dot({array} + {offset}, {data} + {first}, {count}u)")
    step = "" if gain.rows else "    (void)y;  /* the observer gain is zero: the measurement is not read */\n"
    step += "".join(f"    v[{i}] = {_templates.sum_text(name, layout_plan, i, 's->xi')};\n" for i in range(m))
    for i in range(n):
        terms = [_templates.sum_text(name, layout_plan, m + i, "s->xi")] + rows[i]
        step += f"    e[{i}] = " + "\n        + ".join(t for t in terms if t != "0" or len(terms) == 1) + ";\n"
    step += push
    step += (f"    for (i = 0; i < {guard}_N; ++i) {{\n        s->xi[i] = e[i];\n    }}\n"
             f"    for (i = 0; i < {guard}_M; ++i) {{\n        u[i] = v[i];\n    }}\n")
    return SOURCE.format(name=name, G=guard, version=__version__, weights=weights, helpers=helpers, init=init,
                         load=load, real=real, step=step)


def _comment(name: str, controller: ObserverPredictorFeedback, plant: DelaySystem, dtype: str, out: ObserverCExport,
             rings: int) -> str:
    model = controller.model
    feeds = bool(np.any(controller.observer_input))
    design = ("the steady-state Kalman gain (dlqe on the noise covariances W, V)" if controller.error_covariance
              is not None else "placed poles or a given gain")
    radius = float(np.abs(np.linalg.eigvals(controller.error_dynamics)).max())
    full = 8 * (out.n + out.history_length * out.m)
    paragraphs = [
        f"{name}.h: output feedback with sensor delays, an observer in front of predictor feedback (method "
        f"{controller.method!r}), in {dtype}, generated by linpred {__version__}.\n"
        "  u_k = W_u [xi_k; u_(k-1); ...; u_(k-L)]\n"
        "  xi_(k+1) = W_xi [xi_k; u_(k-1); ...; u_(k-L)] + L y_k" + (" + B_0 u_k" if feeds else "") + "\n"
        f"xi_k estimates x(t_k - Dy), Dy = max_j Dy_j = {float(controller.observer_delay)!r} s; the predictor covers "
        "Dy and each input delay.",
        "Model X'(t) = A X(t) + sum_i b_i U_i(t - D_i), measured y_j(t) = c_j^T X(t - Dy_j):\n"
        f"  A = {_matrix(model.A, 6)}\n  B = {_matrix(model.B, 6)}\n  C = {_matrix(model.C, 6)}\n"
        f"  input delays D = {_matrix(model.delays, 19)} s, sensor delays Dy = {_matrix(model.output_delays, 19)} s\n"
        f"  states x = ({', '.join(model.state_labels)}), inputs u = ({', '.join(model.input_labels)}), "
        f"outputs y = ({', '.join(model.output_labels)})",
        f"Sample period dt = {float(controller.dt)!r} s; n = {out.n} states, m = {out.m} inputs, p = {out.p} outputs, "
        f"L = {out.history_length} lags.\nGain u = K x: K = {_matrix(controller.gain, 18)}\n"
        f"Observer: {design},\n  observer gain L = {_matrix(controller.observer_gain, 20)}\n"
        f"  error dynamics F - L C_eff: spectral radius {radius:.12g}",
        f"Memory: state {out.state_bytes} B: the estimate ({out.n}), {int(out.depths.sum())} past inputs (per "
        f"channel {out.depths.tolist()}) and {rings} ring head(s); the estimate with a full L x m history takes "
        f"8 (n + L m) = {full} B. Maps: {out.nonzeros} weights, structural zeros skipped ({out.kernel_bytes} B); "
        f"{out.flops} flops per step.",
        "Rounding, one step from the code's own state (the double maps' own error included):\n"
        "  |u_i - u_i^exact| <= beta_i ||[xi_k; u_(k-1); ...; u_(k-L)]||_inf,\n"
        f"    beta = [{', '.join(f'{v:.4g}' for v in _up(out.rounding_bound))}] (rounded up; "
        f"map size ||W_u,i||_1 = {np.array2string(out.kernel_norm, precision=4, separator=', ')})\n"
        "  |xi_(k+1),i - exact| <= eta_i ||[xi_k; u_(k-1); ...; u_(k-L); y_k]||_inf,\n"
        f"    eta = [{', '.join(f'{v:.4g}' for v in _up(out.estimate_bound))}] (rounded up; "
        f"map size {np.array2string(out.estimate_norm, precision=4, separator=', ')})"]
    paragraphs.append(_stability_paragraph("Exact sampled loop (plant, sensors, observer, predictor) with these maps",
                                           "the double maps", out.stability, out.stability_double))
    return _comment_block(paragraphs)


def export_observer(controller: ObserverPredictorFeedback, directory: Any, name: str, dtype: str,
                    plant: DelaySystem | None, stability: bool) -> ObserverCExport:
    """:func:`~linpred.export_c` for an observer-based controller (`name`, `dtype`, `stability` checked)."""
    plant = _checks.check_plant(controller.model if plant is None else plant, controller.m, controller.n)
    assert plant is not None  # the model stands in
    if plant.p != controller.p:
        raise ValueError(f"`plant` has p={plant.p} measured outputs; the controller reads p={controller.p}. Give the "
                         "plant this controller drives (its C has one row per measured output).")
    n, m, length = controller.n, controller.m, controller.history_length
    stacked = np.vstack([controller.control_kernel, controller.observer_kernel])
    layout_plan = _plan.plan(stacked, n, m, length)
    gain, feed = _Bands.of(np.asarray(controller.observer_gain)), _Bands.of(np.asarray(controller.observer_input))
    beta, norm_u, eta, norm_xi = _bounds(controller, layout_plan, gain, feed, dtype)
    bound, norms = np.concatenate([beta, eta]), np.concatenate([norm_u, norm_xi])
    if dtype == "float" and np.any(bound >= np.where(norms > 0, norms, np.inf)):
        construction = np.concatenate([_construction(controller.predictor), _observer_construction(controller)])
        small = np.hstack([controller.observer_gain, controller.observer_input])  # their weights count for the reason
        matrix = np.hstack([stacked, np.vstack([np.zeros((m, small.shape[1])), small])])
        try:
            _refuse_float(bound, norms, matrix, construction)
        except ValueError as error:
            raise ValueError(f"{error} (Outputs 0..{m - 1} are u_k, {m}.. the next estimate.)") from None
    path = _checks.check_directory(directory, name)

    real_type = _plan.PRECISIONS[dtype][0]
    real, real_size = dtype, np.dtype(real_type).itemsize
    loop = loop_double = None
    if stability:
        law = controller.linear_form().rounded(real_type)  # the maps as the C code stores them
        loop, loop_double = _stability(plant, controller, law, dtype)
    rings = len(layout_plan.rings)
    weights = int(layout_plan.weights.size + gain.weights.size + feed.weights.size)
    out = ObserverCExport(name, dtype, path / f"{name}.h", path / f"{name}.c", n, m, length,
                          layout_plan.depths.copy(), weights, 2 * weights, layout_plan.state_bytes(real_size, n),
                          weights * real_size, beta, norm_u, loop, loop_double, controller.p,
                          float(controller.observer_delay), eta, norm_xi)
    guard = name.upper()
    header = HEADER.format(comment=_comment(name, controller, plant, dtype, out, rings), G=guard, name=name, n=n, m=m,
                           p=controller.p, length=length, held=layout_plan.held, dt=repr(float(controller.dt)),
                           lag=repr(float(controller.observer_delay)), real=real,
                           rings=_templates.ring_members(name, guard, layout_plan, real))
    _write({out.header: header, out.source: _source(name, guard, layout_plan, gain, feed, real, dtype)}, path)
    return out
