"""The real-time iteration's QP straight into a compiled solver, without CasADi's ``conic``.

The solver is the interior-point method of ``ocp_ipm.c`` (:mod:`.ocp_ipm`: it eliminates the
MPC's slacks before its Riccati recursion) or HPIPM's OCP solver; both read the same stage
blocks and answer in the same layout.

CasADi's ``conic`` plugin is general: on every call it allocates HPIPM's five structures
(dimensions, QP, solution, arguments, workspace) afresh and cuts the stage matrices out of
CasADi's sparse ones. On the MPC's 20-stage QP that was 0.41 ms with zero interior-point
iterations, of a 1.28 ms median solve (``bench mpc`` replay, 2-core machine). Here the stage
blocks of :func:`~.hpipm_layout.ocp_blocks` and the NLP's rows are generated to C together
with ``hpipm_qp.c`` (beside this file), which keeps the solver's structures for the life of
the problem; the library is compiled once with the system C compiler against the HPIPM and
BLASFEO in CasADi's wheel and cached like the MPC's other compiled code.

The QP is the one the ``conic`` path solves (the same Hessian, gradient, rows and bounds;
only the initial state's fixed step is folded into stage 0), so the step is the same to
the solvers' tolerance. A test checks the two paths against each other.
"""

from __future__ import annotations

import _ctypes
import ctypes
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from vlm_case.codegen import CompileError, load_compiled
from vlm_case.control.mpc.hpipm_layout import OcpLayout
from vlm_case.control.mpc.layout import NU, NX
from vlm_case.control.mpc.ocp_ipm import solver_sizes

QP_MODES = ("speed_abs", "speed", "balance", "robust")
"""HPIPM's modes, in the order of its ``enum hpipm_mode``."""

_INFO = 5  # iterations, then the stationarity, equality, inequality, complementarity residuals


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


class DirectQp:
    """One problem's compiled QP data and QP solver (``hpipm_qp.c``), called by ctypes.

    :meth:`qp` evaluates the blocks at ``w`` and solves the QP; it returns the step, the
    bound and row multipliers in CasADi's sign convention (as ``conic`` returns them),
    HPIPM's status and its iteration count. :meth:`rows` evaluates the NLP's rows. One
    instance serves every controller of its problem in a process (one call at a time: the
    buffers are its own, the results fresh arrays).
    """

    def __init__(
        self,
        library: ctypes.CDLL,
        layout: OcpLayout,
        sizes: tuple[int, int, int, int],
        qp_options: tuple[str, int, float, float],
        eliminated: list[int] | None,
    ) -> None:
        self._library = library
        self._close = _ctypes.dlclose  # kept: __del__ may run while the interpreter exits
        self._layout = layout
        self._scatter = _Scatter.of(layout)
        self.n_variables, n_parameters, self.n_rows, n_blocks = sizes
        mode, iter_max, tolerance, mu0 = qp_options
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
            ctypes.c_double,
            pointer,
        ]
        library.vc_rti_qp.restype = ctypes.c_int
        library.vc_rti_qp.argtypes = [pointer] * 11
        library.vc_solve_blocks.restype = ctypes.c_int
        library.vc_solve_blocks.argtypes = [pointer] * 4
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
            mu0,
            None if eliminated is None else (ctypes.c_int * len(eliminated))(*eliminated),
        )
        if not handle:
            raise MemoryError("the QP solver's workspace could not be allocated")
        self._handle = pointer(handle)
        self._blocks = np.zeros(n_blocks)
        tail = 2 * NX + NU * NX + NX * NX + NX * len(layout.rows[0])
        self._tail = self._blocks[n_blocks - tail :]  # a view: refreshed by every call
        self._out = np.zeros(self._scatter.size)
        self._info = np.zeros(_INFO)
        # The inputs are copied into buffers of their own, whose addresses are taken once:
        # a copy checks each input's length and type, and costs less than converting every
        # argument on every call (asking an array for its address makes a ctypes object).
        # :meth:`rows` uses the first two (w, p): every call copies all it reads.
        n_w, n_p, n_g = self.n_variables, n_parameters, self.n_rows
        self._inputs = tuple(np.zeros(size) for size in (n_w, n_p, n_w, n_w, n_g, n_g, n_g))
        outputs = (self._blocks, self._out, self._info)
        self._arguments = (self._handle, *map(_pointer, (*self._inputs, *outputs)))

    def __del__(self) -> None:
        handle = getattr(self, "_handle", None)
        if handle is not None:
            self._library.vc_qp_free(handle)
        # Let the loader forget the library too: dlopen finds a library by its path, so a
        # library rebuilt in the cache under the same name would otherwise never be loaded
        # again by this process (ctypes never closes what it opened).
        self._close(self._library._handle)

    def qp(self, *inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
        """(step, lam_x, lam_g, status, iterations) of the QP at
        ``(w, p, lbx, ubx, lbg, ubg, lam_g)``.

        Raises:
            ValueError: an input is not of its length.
            RuntimeError: HPIPM's memory could not be had, or the QP's data failed.
        """
        for buffer, values in zip(self._inputs, inputs, strict=True):
            buffer[:] = values
        status = self._library.vc_rti_qp(*self._arguments)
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

    @property
    def blocks(self) -> np.ndarray:
        """A copy of the stage blocks of the last QP (``hpipm_qp.c``'s layout)."""
        return self._blocks.copy()

    def solve_blocks(self, blocks: np.ndarray) -> tuple[int, int]:
        """(status, iterations) of the QP of ``blocks`` (as :attr:`blocks` gives them), solved
        by this instance's solver without evaluating the blocks: what a benchmark times."""
        if blocks.shape != self._blocks.shape:
            raise ValueError(f"expected {self._blocks.size} block entries, not {blocks.size}")
        self._blocks[:] = blocks
        status = self._library.vc_solve_blocks(
            self._handle, *map(_pointer, (self._blocks, self._out, self._info))
        )
        return int(status), int(self._info[0])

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
        self._inputs[0][:] = w
        self._inputs[1][:] = p
        if self._library.vc_rows(*self._arguments[:3], _pointer(g)) < 0:
            raise RuntimeError("the NLP's rows could not be evaluated")
        return g


def _hpipm_folder() -> Path:
    """CasADi's wheel folder, which holds libhpipm, libblasfeo and their headers."""
    return Path(ca.__file__).parent


def load_direct_qp(
    layout: OcpLayout,
    blocks: ca.Function,
    rows: ca.Function,
    qp_options: tuple[str, int, float, float],
    eliminated: list[int] | None = None,
) -> DirectQp:
    """``blocks`` and ``rows`` generated to C with ``hpipm_qp.c``, compiled (cached) against
    CasADi's HPIPM, and with ``eliminated`` (:func:`.ocp_ipm.eliminated_controls`) also
    ``ocp_ipm.c``, which then solves the QPs. ``qp_options``: HPIPM's mode, the iteration
    cap, the tolerance and the initial barrier parameter ``mu0``.

    Raises:
        CompileError: no compiler, a failed build, or HPIPM's library or headers missing
            from CasADi's wheel.
        StructureError: ``eliminated`` leaves stages with different numbers of controls.
    """
    folder = _hpipm_folder()
    if not (folder / "include" / "hpipm_d_ocp_qp_ipm.h").is_file():
        raise CompileError(f"HPIPM's headers are not in {folder / 'include'}")
    if not list(folder.glob("libhpipm.so*")) or not list(folder.glob("libblasfeo.so*")):
        raise CompileError(f"HPIPM's library is not in {folder}")

    here = resources.files("vlm_case.control.mpc")
    ours = "\n#define VC_CASADI_FUNCTIONS\n" + here.joinpath("hpipm_qp.c").read_text("utf-8")
    if eliminated is not None:
        nx, nu, kept = solver_sizes(layout, eliminated)
        defines = f"#define VC_NX {nx}\n#define VC_NU {nu}\n#define VC_NR {kept}\n"
        ipm = here.joinpath("ocp_ipm.c").read_text("utf-8")
        ours = f"\n{defines}{ipm}\n#define VC_OCP_IPM\n{ours}"

    def generate(scratch: Path) -> Path:
        generator = ca.CodeGenerator("rti_hpipm.c", {"with_header": False})
        generator.add(blocks)
        generator.add(rows)
        generator.generate(f"{scratch}{os.sep}")
        source = scratch / "rti_hpipm.c"
        with source.open("a", encoding="utf-8") as handle:
            handle.write(ours)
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
    library = load_compiled(generate, "mpc", load, flags, "compiling the MPC's QP and its solver")
    sizes = (blocks.size1_in(0), blocks.size1_in(1), rows.size1_out(0), blocks.size1_out(0))
    return DirectQp(library, layout, sizes, qp_options, eliminated)
