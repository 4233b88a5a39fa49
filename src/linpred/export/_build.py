"""Compile exported code into a shared library and call it through ctypes (the tests and the benchmark).

A small driver compiled beside ``NAME.c`` adds ``NAME_state_size`` (the real
``sizeof(NAME_state)``) and ``NAME_run``, which calls ``NAME_step`` over many
states in a C loop, so that a timing measures the step and not the ctypes
call.
"""

import ctypes
import os
import pathlib
import shutil
import subprocess
from string import Template
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._observer import ObserverCExport
from ._results import FormCExport
from .c import CExport

#: The strict flags the generated code must pass.
FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")

DRIVER = Template("""\
#include <stddef.h>
#include "${name}.h"

size_t ${name}_state_size(void);
void ${name}_run(${name}_state *s, const ${name}_real *x, ${name}_real *u, long steps);

size_t ${name}_state_size(void)
{
    return sizeof(${name}_state);
}

void ${name}_run(${name}_state *s, const ${name}_real *x, ${name}_real *u, long steps)
{
    long k;
    for (k = 0; k < steps; ++k) {
        ${name}_step(s, x + k * ${GUARD}_N, u + k * ${GUARD}_M);
    }
}
""")


def find_compiler() -> str | None:
    """Path of ``$CC``, ``cc`` or ``gcc``; None if there is none."""
    for candidate in (os.environ.get("CC"), "cc", "gcc"):
        if candidate and shutil.which(candidate):
            return shutil.which(candidate)
    return None


OBSERVER_DRIVER = Template("""\
#include <stddef.h>
#include "${name}.h"

size_t ${name}_state_size(void);
void ${name}_run(${name}_state *s, const ${name}_real *y, ${name}_real *u, ${name}_real *xi, long steps);

size_t ${name}_state_size(void)
{
    return sizeof(${name}_state);
}

/* NAME_step over the measurements y (steps, P); u_k and the estimate after each step, xi_(k+1), recorded */
void ${name}_run(${name}_state *s, const ${name}_real *y, ${name}_real *u, ${name}_real *xi, long steps)
{
    long k;
    for (k = 0; k < steps; ++k) {
        ${name}_step(s, y + k * ${GUARD}_P, u + k * ${GUARD}_M);
        ${name}_estimate(s, xi + k * ${GUARD}_N);
    }
}
""")


class Compiled:
    """The code of a :class:`~linpred.export.CExport`, compiled with :data:`FLAGS` and loaded with ctypes."""

    driver: Template = DRIVER

    def __init__(self, export: CExport, build: pathlib.Path, *, compiler: str | None = None,
                 optimize: str = "-O2") -> None:
        compiler = compiler or find_compiler()
        if compiler is None:
            raise RuntimeError("No C compiler found (looked for $CC, cc and gcc).")
        name = export.name
        driver = build / f"{name}_driver.c"
        driver.write_text(self.driver.substitute(name=name, GUARD=name.upper()))
        library = build / f"lib{name}.so"
        command = [compiler, *FLAGS, optimize, "-fPIC", "-shared", f"-I{export.header.parent}",
                   str(export.source), str(driver), "-o", str(library)]
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode:
            raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr}")
        self.real = np.float32 if export.dtype == "float" else np.float64
        self.n, self.m, self.length = export.n, export.m, export.history_length
        self._lib = ctypes.CDLL(str(library))
        self._lib[f"{name}_state_size"].restype = ctypes.c_size_t
        self.state_size = int(self._lib[f"{name}_state_size"]())
        self._init, self._load = self._lib[f"{name}_init"], self._lib[f"{name}_load_history"]
        self._step, self._run = self._lib[f"{name}_step"], self._lib[f"{name}_run"]
        self._run.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long]
        for function in (self._init, self._load, self._step):
            arguments = 1 if function is self._init else 2 if function is self._load else 3
            function.argtypes = [ctypes.c_void_p] * arguments

    def new_state(self, u_past: ArrayLike | None = None) -> Any:
        """A fresh ``NAME_state`` (8-byte aligned), from ``NAME_init`` or ``NAME_load_history(u_past)``."""
        state = (ctypes.c_double * max(1, -(-self.state_size // 8)))()
        if u_past is None:
            self._init(state)
        else:
            past = np.ascontiguousarray(u_past, dtype=self.real).reshape(self.m, self.length)
            self._load(state, past.ctypes.data)
        return state

    def step(self, state: Any, x: ArrayLike) -> NDArray[Any]:
        """``NAME_step``: ``u_k`` for ``x_k``, pushed into `state`."""
        x = np.ascontiguousarray(x, dtype=self.real)
        u = np.empty(self.m, dtype=self.real)
        self._step(state, x.ctypes.data, u.ctypes.data)
        return u

    def run(self, state: Any, xs: ArrayLike) -> NDArray[Any]:
        """``NAME_step`` over the rows of `xs` (steps, n) in one C loop; the inputs, shape (steps, m)."""
        xs = np.ascontiguousarray(xs, dtype=self.real)
        us = np.empty((xs.shape[0], self.m), dtype=self.real)
        self._run(state, xs.ctypes.data, us.ctypes.data, xs.shape[0])
        return us


class CompiledObserver(Compiled):
    """The code of an observer-based controller's export: steps take measurements, the estimate can be set and read."""

    driver = OBSERVER_DRIVER

    def __init__(self, export: CExport, build: pathlib.Path, *, compiler: str | None = None,
                 optimize: str = "-O2") -> None:
        super().__init__(export, build, compiler=compiler, optimize=optimize)
        assert isinstance(export, ObserverCExport), "an observer-based controller's export"
        self.p = export.p
        self._set, self._get = self._lib[f"{export.name}_load_estimate"], self._lib[f"{export.name}_estimate"]
        self._set.argtypes = self._get.argtypes = [ctypes.c_void_p] * 2
        self._run.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_long]

    def new_state(self, u_past: ArrayLike | None = None, estimate: ArrayLike | None = None) -> Any:
        """``NAME_init`` or ``NAME_load_history(u_past)``, then ``NAME_load_estimate(estimate)`` if given."""
        state = super().new_state(u_past)
        if estimate is not None:
            self._set(state, np.ascontiguousarray(estimate, dtype=self.real).ctypes.data)
        return state

    def estimate(self, state: Any) -> NDArray[Any]:
        """``NAME_estimate``: the estimate ``xi_k`` held in `state`."""
        xi = np.empty(self.n, dtype=self.real)
        self._get(state, xi.ctypes.data)
        return xi

    def run(self, state: Any, ys: ArrayLike) -> NDArray[Any]:
        """``NAME_step`` over the rows of `ys` (steps, p) in one C loop; the inputs, shape (steps, m)."""
        return self.run_observer(state, ys)[0]

    def run_observer(self, state: Any, ys: ArrayLike) -> tuple[NDArray[Any], NDArray[Any]]:
        """``NAME_step`` over the rows of `ys` (steps, p) in one C loop.

        Returns the inputs (steps, m) and the estimate after each step (steps, n).
        """
        ys = np.ascontiguousarray(ys, dtype=self.real)
        us = np.empty((ys.shape[0], self.m), dtype=self.real)
        xis = np.empty((ys.shape[0], self.n), dtype=self.real)
        self._run(state, ys.ctypes.data, us.ctypes.data, xis.ctypes.data, ys.shape[0])
        return us, xis


FORM_DRIVER = Template("""\
#include <stddef.h>
#include "${name}.h"

size_t ${name}_state_size(void);
void ${name}_run(${name}_state *s, const ${name}_real *w, const ${name}_real *r, ${name}_real *u, ${name}_real *xi,
                 long steps);

size_t ${name}_state_size(void)
{
    return sizeof(${name}_state);
}

/* NAME_step over w (steps, W) and r (steps, R); u_k and the state after each step, xi_(k+1), recorded */
void ${name}_run(${name}_state *s, const ${name}_real *w, const ${name}_real *r, ${name}_real *u, ${name}_real *xi,
                 long steps)
{
    long k;
    for (k = 0; k < steps; ++k) {
        ${name}_step(s, w + k * ${GUARD}_W, ${GUARD}_R ? r + k * ${GUARD}_R : NULL, u + k * ${GUARD}_M);
        ${name}_xi(s, xi + k * ${GUARD}_Q);
    }
}
""")


class CompiledForm(Compiled):
    """The code of a controller exported through its linear form: steps take ``w_k`` and ``r_k``, ``xi`` is read."""

    driver = FORM_DRIVER

    def __init__(self, export: CExport, build: pathlib.Path, *, compiler: str | None = None,
                 optimize: str = "-O2") -> None:
        super().__init__(export, build, compiler=compiler, optimize=optimize)
        assert isinstance(export, FormCExport), "a controller exported through its form"
        self.q, self.p_r = export.q, export.p_r
        self._set, self._get = self._lib[f"{export.name}_load_xi"], self._lib[f"{export.name}_xi"]
        self._set.argtypes = self._get.argtypes = [ctypes.c_void_p] * 2
        self._step.argtypes = [ctypes.c_void_p] * 4
        self._run.argtypes = [ctypes.c_void_p] * 5 + [ctypes.c_long]

    def new_state(self, u_past: ArrayLike | None = None, xi: ArrayLike | None = None) -> Any:
        """``NAME_init`` or ``NAME_load_history(u_past)``, then ``NAME_load_xi(xi)`` if given."""
        state = super().new_state(u_past)
        if xi is not None:
            self._set(state, np.ascontiguousarray(xi, dtype=self.real).ctypes.data)
        return state

    def xi(self, state: Any) -> NDArray[Any]:
        """``NAME_xi``: the controller's state ``xi_k`` held in `state`."""
        xi = np.empty(max(self.q, 1), dtype=self.real)
        self._get(state, xi.ctypes.data)
        return xi[:self.q]

    def run(self, state: Any, xs: ArrayLike, rs: ArrayLike | None = None) -> NDArray[Any]:
        """``NAME_step`` over the rows of `xs` (steps, W) and `rs` (steps, R; default zero); the inputs (steps, m)."""
        return self.run_form(state, xs, rs)[0]

    def run_form(self, state: Any, ws: ArrayLike, rs: ArrayLike | None = None) -> tuple[NDArray[Any], NDArray[Any]]:
        """``NAME_step`` over the rows of `ws` (steps, W) and `rs` (steps, R) in one C loop.

        Returns the inputs (steps, m) and the state after each step (steps, q).
        """
        ws = np.ascontiguousarray(ws, dtype=self.real)
        steps = ws.shape[0]
        rs = np.zeros((steps, self.p_r)) if rs is None else rs
        rs = np.ascontiguousarray(rs, dtype=self.real).reshape(steps, self.p_r)
        us = np.empty((steps, self.m), dtype=self.real)
        xis = np.empty((steps, max(self.q, 1)), dtype=self.real)  # NAME_xi writes nothing when q = 0
        self._run(state, ws.ctypes.data, rs.ctypes.data if self.p_r else None, us.ctypes.data, xis.ctypes.data,
                  steps)
        return us, xis[:, :self.q]
