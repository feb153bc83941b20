"""The real-time iteration's QP straight into HPIPM: stage blocks out of one compiled function.

CasADi's ``conic("hpipm")`` plugin is general: on every call it allocates HPIPM's five
structures afresh and cuts the stage matrices out of CasADi's sparse ones. On the MPC's
20-stage QP that overhead was about 0.4 ms of a 1.3 ms solve (0.41 ms with zero interior-point
iterations, measured on the ``bench mpc`` replay). Here:

1. :class:`OcpLayout` reads, once per problem, where each stage's states, controls and rows sit
   in the NLP (from the row names the program writes) and checks that the program has the
   stage structure a Riccati solver needs: the cost Hessian block-diagonal per stage, each
   row touching only its own stage, each dynamics row ``+-(f(x_k, u_k) - x_{k+1})``.
2. :func:`ocp_blocks` is one CasADi function that returns every stage's dense blocks (A, B, b,
   Q, S, R, q, r, the boxes, C, D and the row bounds) of the QP at ``w``; the sparse-to-dense
   cut happens symbolically, so the compiled code only evaluates nonzeros.
3. ``hpipm_qp.c`` (beside this file) keeps HPIPM's structures for the life of the problem
   and copies the blocks in; it is compiled once with the system C compiler against the
   HPIPM and BLASFEO libraries in CasADi's wheel (cached like the MPC's other compiled code).

The QP is the one the ``conic`` path solves (the same Hessian, gradient, rows and bounds), so
the step is the same to HPIPM's tolerance, except that the initial state's step, fixed by its
rows, is folded into stage 0 (HPIPM's stage 0 has no state), so it holds exactly even when
HPIPM stops at its iteration cap. A test checks the two paths against each other.
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from vlm_case.codegen import CompileError, load_compiled
from vlm_case.control.mpc.layout import NU, NX

QP_MODES = ("speed_abs", "speed", "balance", "robust")
"""HPIPM's modes, in the order of its ``enum hpipm_mode``."""

_INFO = 5  # iterations, then the stationarity, equality, inequality, complementarity residuals


class StructureError(ValueError):
    """The program does not have the stage structure HPIPM's OCP solver needs."""


def _stage_of(names: tuple[str, ...], stages: tuple[int, ...], prefix: str, k: int) -> list[int]:
    return [
        i
        for i, (name, stage) in enumerate(zip(names, stages, strict=True))
        if stage == k and name.startswith(prefix)
    ]


@dataclass(frozen=True)
class OcpLayout:
    """Where HPIPM's stage quantities sit in the NLP's decision vector and rows.

    Attributes:
        horizon: N.
        x_index: decision-vector indices of x_k (k = 0 .. N).
        u_index: decision-vector indices of u_k (k < N).
        box_u: per stage, the positions within those controls that have a finite bound.
        box_x: per stage k >= 1, the positions within x_k that have a finite bound (x_0 is
            the initial state: HPIPM's stage 0 has no state).
        rows: per stage, its general rows (neither dynamics nor initial state).
        dynamics: per stage k < N, the rows of x_{k+1}'s components, in order.
        initial: the initial-state rows, in the order of x_0's components.
        dynamics_sign, initial_sign: the sign of x_{k+1} in the dynamics rows and of x_0 in
            the initial-state rows.
    """

    horizon: int
    x_index: tuple[np.ndarray, ...]
    u_index: tuple[np.ndarray, ...]
    box_u: tuple[np.ndarray, ...]
    box_x: tuple[np.ndarray, ...]
    rows: tuple[np.ndarray, ...]
    dynamics: tuple[np.ndarray, ...]
    initial: np.ndarray
    dynamics_sign: float
    initial_sign: float

    @classmethod
    def of(
        cls,
        horizon: int,
        names: tuple[str, ...],
        stages: tuple[int, ...],
        bounds: tuple[np.ndarray, np.ndarray],
        jacobian: Any,
        hessian: Any,
    ) -> OcpLayout:
        """The layout of a program written by :mod:`.stages`.

        Args:
            horizon: N.
            names, stages: each row's name and stage.
            bounds: lbx, ubx.
            jacobian, hessian: the QP's Jacobian of g and Hessian by w, as SX.
        """
        n, stride = horizon, NX + NU
        lbx, ubx = bounds
        x_index = tuple(np.arange(NX) + k * stride for k in range(n + 1))
        dynamics = tuple(np.array(_stage_of(names, stages, "dyn", k)) for k in range(n))
        initial = np.array(_stage_of(names, stages, "init", 0))
        rows = tuple(
            np.array(
                [
                    i
                    for i, (name, stage) in enumerate(zip(names, stages, strict=True))
                    if stage == k and not name.startswith(("dyn", "init"))
                ],
                dtype=np.intp,
            )
            for k in range(n + 1)
        )
        if len(initial) != NX or any(len(d) != NX for d in dynamics):
            raise StructureError("expected NX dynamics rows per stage and NX initial-state rows")
        u_index = tuple(np.arange(NU) + k * stride + NX for k in range(n))
        finite_x = np.isfinite(lbx) | np.isfinite(ubx)
        box_u = tuple(np.flatnonzero(finite_x[u]) for u in u_index)
        box_x = tuple(
            np.flatnonzero(finite_x[x]) if k else np.arange(0) for k, x in enumerate(x_index)
        )
        layout = cls(
            n,
            x_index,
            u_index,
            box_u,
            box_x,
            rows,
            dynamics,
            initial,
            _identity_sign(jacobian[dynamics[0].tolist(), x_index[1].tolist()], "dynamics"),
            _identity_sign(jacobian[initial.tolist(), x_index[0].tolist()], "initial state"),
        )
        layout.check(jacobian, hessian)
        return layout

    def stage_variables(self, k: int) -> np.ndarray:
        """x_k then u_k (x_N alone): the variables stage k's rows may touch."""
        if k < self.horizon:
            return np.concatenate([self.x_index[k], self.u_index[k]])
        return self.x_index[k]

    def check(self, jacobian: Any, hessian: Any) -> None:
        """Raise :class:`StructureError` where a row or the Hessian leaves its stage."""
        columns_of = _columns_by_row(jacobian.sparsity())
        for k in range(self.horizon + 1):
            own = set(self.stage_variables(k).tolist())
            for i in self.rows[k].tolist() + (self.initial.tolist() if k == 0 else []):
                if not columns_of[i] <= own:
                    raise StructureError(f"row {i} of stage {k} touches another stage")
            if k < self.horizon:
                allowed = own | set(self.x_index[k + 1].tolist())
                for k_row, i in enumerate(self.dynamics[k].tolist()):
                    if not columns_of[i] <= allowed:
                        raise StructureError(f"dynamics row {k_row} of stage {k} leaves it")
        stage = np.empty(hessian.size1(), dtype=np.intp)
        for k in range(self.horizon + 1):
            stage[self.stage_variables(k)] = k
        rows, columns = hessian.sparsity().get_triplet()
        if np.any(stage[np.asarray(rows)] != stage[np.asarray(columns)]):
            raise StructureError("the Hessian couples two stages")

    def dimensions(self) -> dict[str, list[int]]:
        """HPIPM's per-stage sizes."""
        n = self.horizon
        return {
            "nx": [0] + [NX] * n,
            "nu": [len(u) for u in self.u_index] + [0],
            "nbx": [0] + [len(b) for b in self.box_x[1:]],
            "nbu": [len(b) for b in self.box_u] + [0],
            "ng": [len(r) for r in self.rows],
        }


def _columns_by_row(sparsity: Any) -> list[set[int]]:
    rows, columns = sparsity.get_triplet()
    found: list[set[int]] = [set() for _ in range(sparsity.size1())]
    for row, column in zip(rows, columns, strict=True):
        found[row].add(column)
    return found


def _identity_sign(block: Any, what: str) -> float:
    """+1 or -1 where ``block`` is that multiple of the identity (else StructureError)."""
    if block.is_constant():
        dense = np.asarray(ca.DM(ca.evalf(block)))
        for sign in (1.0, -1.0):
            if np.array_equal(dense, sign * np.eye(dense.shape[0])):
                return sign
    raise StructureError(f"the {what} rows are not +-identity in the next state")


def ocp_blocks(
    layout: OcpLayout, qp: tuple[Any, Any, Any, Any, Any], w: Any, p: Any
) -> ca.Function:
    """``(w, p, lbx, ubx, lbg, ubg, lam_g) -> blocks``: every stage's dense blocks, in the
    order ``hpipm_qp.c`` reads them (its header comment), for the QP of the step from ``w``.

    ``qp`` is the QP data as SX over ``w``, ``p`` and ``lam_g``: Hessian, gradient, rows,
    Jacobian, and the symbol ``lam_g`` (the Hessian may depend on it).
    """
    hessian, gradient, g, jacobian, multipliers = qp
    n_w, n_g = w.size1(), g.size1()
    lbx, ubx = ca.SX.sym("lbx", n_w), ca.SX.sym("ubx", n_w)
    lbg, ubg = ca.SX.sym("lbg", n_g), ca.SX.sym("ubg", n_g)
    parts: list[Any] = []

    def add(*pieces: Any) -> None:
        parts.extend(ca.vec(ca.densify(piece)) for piece in pieces)

    s_dyn, s_init = layout.dynamics_sign, layout.initial_sign
    # The initial state is fixed: its step (s dx_0 = lbg - g on the initial rows) is known
    # exactly and folds into stage 0, which HPIPM then sees without a state (nx_0 = 0).
    initial = layout.initial.tolist()
    x_0 = layout.x_index[0].tolist()
    dx_0 = s_init * (lbg[initial] - g[initial])
    for k in range(layout.horizon + 1):
        xs = layout.x_index[k].tolist() if k else []
        us = layout.u_index[k].tolist() if k < layout.horizon else []
        if k < layout.horizon:
            # s dx' + J_x dx + J_u du = lbg - g  =>  dx' = -s J_x dx - s J_u du + s (lbg - g)
            dyn = layout.dynamics[k].tolist()
            b = s_dyn * (lbg[dyn] - g[dyn])
            if k == 0:
                b -= s_dyn * (jacobian[dyn, x_0] @ dx_0)
            add(-s_dyn * jacobian[dyn, xs], -s_dyn * jacobian[dyn, us], b)
        r = gradient[us] + (hessian[us, x_0] @ dx_0 if k == 0 else 0.0)
        add(hessian[xs, xs], hessian[us, xs], hessian[us, us], gradient[xs], r)
        if k:
            boxed = layout.x_index[k][layout.box_x[k]].tolist()
            add(lbx[boxed] - w[boxed], ubx[boxed] - w[boxed])
        if k < layout.horizon:
            boxed = layout.u_index[k][layout.box_u[k]].tolist()
            add(lbx[boxed] - w[boxed], ubx[boxed] - w[boxed])
        rows = layout.rows[k].tolist()
        if rows:
            moved = jacobian[rows, x_0] @ dx_0 if k == 0 else 0.0
            lower, upper = lbg[rows] - g[rows] - moved, ubg[rows] - g[rows] - moved
            add(jacobian[rows, xs], jacobian[rows, us], lower, upper)
    # After the blocks (hpipm_qp.c does not read them): dx_0, and what recovers the initial
    # rows' multipliers from x_0's stationarity: H_00 dx_0 + grad_0, H_u0, J_dyn0, J_rows0.
    u_0, dyn_0, rows_0 = (
        layout.u_index[0].tolist(),
        layout.dynamics[0].tolist(),
        layout.rows[0].tolist(),
    )
    add(
        dx_0,
        hessian[x_0, x_0] @ dx_0 + gradient[x_0],
        hessian[u_0, x_0],
        jacobian[dyn_0, x_0],
        jacobian[rows_0, x_0],
    )
    return ca.Function(
        "rti_ocp_blocks",
        [w, p, lbx, ubx, lbg, ubg, multipliers],
        [ca.vertcat(*parts)],
        ["w", "p", "lbx", "ubx", "lbg", "ubg", "lam_g"],
        ["blocks"],
    )


@dataclass(frozen=True)
class _Scatter:
    """Where each entry of the C solver's output goes in the NLP's step and multipliers."""

    size: int
    step: tuple[np.ndarray, np.ndarray]  # (output positions, decision indices)
    bounds: tuple[np.ndarray, np.ndarray, np.ndarray]  # (lower pos, upper pos, decision idx)
    rows: tuple[np.ndarray, np.ndarray, np.ndarray]  # (lower pos, upper pos, row idx)
    dynamics: tuple[np.ndarray, np.ndarray]  # (pi positions, row indices)

    @classmethod
    def of(cls, layout: OcpLayout) -> _Scatter:
        """The output order of ``hpipm_qp.c``, stage by stage."""
        dims = layout.dimensions()
        lists: dict[str, list[int]] = {
            name: []
            for name in (
                "step_out",
                "step_to",
                "bound_lo",
                "bound_hi",
                "bound_to",
                "row_lo",
                "row_hi",
                "row_to",
                "pi_out",
                "pi_to",
            )
        }
        position = 0

        def take(count: int) -> list[int]:
            nonlocal position
            taken = list(range(position, position + count))
            position += count
            return taken

        for k in range(layout.horizon + 1):
            nu, nx = dims["nu"][k], dims["nx"][k]
            nbu, nbx, ng = dims["nbu"][k], dims["nbx"][k], dims["ng"][k]
            lists["step_out"] += take(nu) + take(nx)
            lists["step_to"] += (layout.u_index[k].tolist() if nu else []) + (
                layout.x_index[k].tolist() if nx else []
            )
            if k < layout.horizon:
                lists["pi_out"] += take(NX)
                lists["pi_to"] += layout.dynamics[k].tolist()
            if nbu:
                lists["bound_lo"] += take(nbu)
                lists["bound_hi"] += take(nbu)
                lists["bound_to"] += layout.u_index[k][layout.box_u[k]].tolist()
            if nbx:
                lists["bound_lo"] += take(nbx)
                lists["bound_hi"] += take(nbx)
                lists["bound_to"] += layout.x_index[k][layout.box_x[k]].tolist()
            if ng:
                lists["row_lo"] += take(ng)
                lists["row_hi"] += take(ng)
                lists["row_to"] += layout.rows[k].tolist()
        arrays = {name: np.array(values, dtype=np.intp) for name, values in lists.items()}
        return cls(
            size=position,
            step=(arrays["step_out"], arrays["step_to"]),
            bounds=(arrays["bound_lo"], arrays["bound_hi"], arrays["bound_to"]),
            rows=(arrays["row_lo"], arrays["row_hi"], arrays["row_to"]),
            dynamics=(arrays["pi_out"], arrays["pi_to"]),
        )


def _pointer(values: np.ndarray) -> int:
    return int(values.ctypes.data)


class DirectHpipm:
    """One problem's compiled QP data and HPIPM solver (``hpipm_qp.c``), called by ctypes.

    :meth:`qp` evaluates the blocks at ``w`` and solves the QP; it returns the step, the
    bound and row multipliers in CasADi's sign convention (as ``conic`` returns them),
    HPIPM's status and its iteration count. :meth:`rows` evaluates the NLP's rows.
    """

    def __init__(
        self,
        library: ctypes.CDLL,
        layout: OcpLayout,
        sizes: tuple[int, int, int],
        qp_options: tuple[str, int, float],
    ) -> None:
        self._library = library
        self._layout = layout
        self._scatter = _Scatter.of(layout)
        self.n_variables, self.n_rows, n_blocks = sizes
        mode, iter_max, tolerance = qp_options
        dims = layout.dimensions()
        ints = [(ctypes.c_int * len(dims[name]))(*dims[name]) for name in dims]
        box_x = [i for b in layout.box_x for i in b.tolist()]
        box_u = [i for b in layout.box_u for i in b.tolist()]
        pointer = ctypes.c_void_p
        library.vc_qp_create.restype = pointer
        library.vc_qp_create.argtypes = [
            ctypes.c_int,
            *[pointer] * 7,
            ctypes.c_int,
            ctypes.c_int,
            ctypes.c_double,
            ctypes.c_int,
        ]
        library.vc_rti_qp.restype = ctypes.c_int
        library.vc_rti_qp.argtypes = [pointer] * 11
        library.vc_rows.restype = ctypes.c_int
        library.vc_rows.argtypes = [pointer] * 4
        library.vc_qp_free.argtypes = [pointer]
        handle = library.vc_qp_create(
            layout.horizon,
            *ints,
            (ctypes.c_int * max(len(box_x), 1))(*box_x),
            (ctypes.c_int * max(len(box_u), 1))(*box_u),
            QP_MODES.index(mode),
            iter_max,
            tolerance,
            1,
        )
        if not handle:
            raise MemoryError("HPIPM's workspace could not be allocated")
        self._handle = pointer(handle)
        self._blocks = np.zeros(n_blocks)
        tail = 2 * NX + NU * NX + NX * NX + NX * len(layout.rows[0])
        self._tail = self._blocks[n_blocks - tail :]  # a view: refreshed by every call
        self._out = np.zeros(self._scatter.size)
        self._info = np.zeros(_INFO)

    def __del__(self) -> None:
        handle = getattr(self, "_handle", None)
        if handle is not None:
            self._library.vc_qp_free(handle)

    def qp(self, *inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
        """(step, lam_x, lam_g, status, iterations) of the QP at
        ``(w, p, lbx, ubx, lbg, ubg, lam_g)``.

        Raises:
            RuntimeError: HPIPM's memory could not be had, or the QP's data failed.
        """
        arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in inputs]
        status = self._library.vc_rti_qp(
            self._handle,
            *map(_pointer, arrays),
            _pointer(self._blocks),
            _pointer(self._out),
            _pointer(self._info),
        )
        if status < 0:
            raise RuntimeError(f"the RTI's QP could not be set up (code {status})")
        out, scatter, layout = self._out, self._scatter, self._layout
        step = np.zeros(self.n_variables)
        step[scatter.step[1]] = out[scatter.step[0]]
        lam_x = np.zeros(self.n_variables)
        lo, hi, to = scatter.bounds
        lam_x[to] = out[hi] - out[lo]
        lam_g = np.zeros(self.n_rows)
        lo, hi, to = scatter.rows
        lam_g[to] = out[hi] - out[lo]
        # HPIPM's pi is the multiplier of x_{k+1} = A x + B u + b; a row +-(f - x_{k+1})
        # carries it with the row's sign reversed.
        positions, to = scatter.dynamics
        lam_g[to] = -layout.dynamics_sign * out[positions]
        self._initial_step(step, lam_g)
        return step, lam_x, lam_g, status, int(self._info[0])

    def _initial_step(self, step: np.ndarray, lam_g: np.ndarray) -> None:
        """x_0's step and the initial rows' multipliers, from the blocks' tail (x_0 left the
        QP): the multipliers make x_0's stationarity hold, grad_x0 L = 0."""
        layout, tail = self._layout, self._tail
        dx_0, gradient = tail[:NX], tail[NX : 2 * NX]
        rows_0, dyn_0 = layout.rows[0], layout.dynamics[0]
        h_u0 = tail[2 * NX : 2 * NX + NU * NX].reshape((NX, NU)).T  # column-major NU x NX
        rest = tail[2 * NX + NU * NX :]
        j_dyn = rest[: NX * NX].reshape((NX, NX)).T
        j_rows = rest[NX * NX :].reshape((NX, len(rows_0))).T
        step[layout.x_index[0]] = dx_0
        stationarity = (
            gradient
            + h_u0.T @ step[layout.u_index[0]]
            + j_dyn.T @ lam_g[dyn_0]
            + j_rows.T @ lam_g[rows_0]
        )
        lam_g[layout.initial] = -layout.initial_sign * stationarity

    def rows(self, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The NLP's rows at ``w``."""
        g = np.zeros(self.n_rows)
        w, p = (np.ascontiguousarray(a, dtype=np.float64) for a in (w, p))
        if self._library.vc_rows(self._handle, _pointer(w), _pointer(p), _pointer(g)) < 0:
            raise RuntimeError("the NLP's rows could not be evaluated")
        return g


def _hpipm_folder() -> Path:
    """CasADi's wheel folder, which holds libhpipm, libblasfeo and their headers."""
    return Path(ca.__file__).parent


def load_direct_hpipm(
    layout: OcpLayout, blocks: ca.Function, rows: ca.Function, qp_options: tuple[str, int, float]
) -> DirectHpipm:
    """``blocks`` and ``rows`` generated to C with ``hpipm_qp.c``, compiled (cached) against
    CasADi's HPIPM. ``qp_options``: HPIPM's mode, iteration cap and tolerance.

    Raises:
        CompileError: no compiler, a failed build, or HPIPM's library or headers missing
            from CasADi's wheel.
    """
    folder = _hpipm_folder()
    if not (folder / "include" / "hpipm_d_ocp_qp_ipm.h").is_file():
        raise CompileError(f"HPIPM's headers are not in {folder / 'include'}")
    if not list(folder.glob("libhpipm.so*")) or not list(folder.glob("libblasfeo.so*")):
        raise CompileError(f"HPIPM's library is not in {folder}")

    def generate(scratch: Path) -> Path:
        generator = ca.CodeGenerator("rti_hpipm.c", {"with_header": False})
        generator.add(blocks)
        generator.add(rows)
        generator.generate(f"{scratch}{os.sep}")
        source = scratch / "rti_hpipm.c"
        ours = resources.files("vlm_case.control.mpc").joinpath("hpipm_qp.c").read_text("utf-8")
        with source.open("a", encoding="utf-8") as handle:
            handle.write("\n#define VC_CASADI_FUNCTIONS\n" + ours)
        return source

    def load(library: Path) -> ctypes.CDLL:
        try:
            return ctypes.CDLL(str(library))
        except OSError as error:
            raise RuntimeError(str(error)) from error

    flags = (
        "-O2",
        f"-I{folder / 'include'}",
        f"-L{folder}",
        f"-Wl,-rpath,{folder}",
        "-Wl,--no-as-needed",
        "-lhpipm",
        "-lblasfeo",
    )
    library = load_compiled(generate, "mpc", load, flags, "compiling the MPC's QP and HPIPM call")
    sizes = (blocks.size1_in(0), rows.size1_out(0), blocks.size1_out(0))
    return DirectHpipm(library, layout, sizes, qp_options)


__all__ = ["DirectHpipm", "OcpLayout", "StructureError", "load_direct_hpipm", "ocp_blocks"]
