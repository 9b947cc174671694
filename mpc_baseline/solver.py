"""IPOPT solvers of both MPC stages, their NLP functions compiled to C once per machine.

CasADi evaluates SX functions in a virtual machine; IPOPT spends most of a stage-1 solve
in them (the exact Hessian of the obstacle rows). Compiled with `cc -O1`, the same
operations in the same order give the same numbers (bit-identical plans) in about 25 %
less time. The shared library is cached under `$GUIDEDOG_CACHE` (default
`~/.cache/guidedog`), keyed by the NLP itself, so a changed problem compiles anew; the
first build of stage 1 takes about a minute. Every use touches a library; a build removes
those unused for CACHE_DAYS (each changed problem leaves a ~5 MB one behind). Without a
working C compiler the solver falls back to the virtual machine with a warning: slower,
same results.

Ctrl-C: CasADi checks for a signal inside IPOPT's callbacks and, when Python's handler raises
KeyboardInterrupt there, catches it, logs `KeyboardInterruptException` and returns the status
`NonIpopt_Exception_Thrown`, which the MPC would count as a failed plan and go on. `Solver`
keeps the signal from CasADi for the length of a solve (a handler that notes it) and raises it
again once the solve returns, so Ctrl-C ends a run as anywhere else, a solve later at most.

`PlanFailed` is the one exception a stage raises for "no plan this time": a solver failure or
a documented degenerate input. The controller catches it, and only it, where it plans.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
import warnings
from pathlib import Path

import casadi as ca

from .params import IpoptOptions

CFLAGS = ("-O1", "-fPIC", "-shared")  # -O1: -O2 compiles 1.6x longer for no measurable gain
CACHE_DAYS = 30


class PlanFailed(Exception):
    """A stage has no plan this time: its solver failed (``status``, IPOPT's or the stage's), or
    its inputs are one of its documented degenerate cases. ``solve_time_s``: wall time spent."""

    def __init__(self, status: str, solve_time_s: float | None = None) -> None:
        super().__init__(status)
        self.status, self.solve_time_s = status, solve_time_s


def require(plan):
    """``plan`` (a stage's HumanPlan or RobotPlan) if its solve succeeded, else PlanFailed with
    its status and solve time."""
    if not plan.success:
        raise PlanFailed(plan.status, plan.solve_time_s)
    return plan


class Solver:
    """A CasADi nlpsol that gives a Ctrl-C back: ``solver(**args)`` returns the solution,
    ``stats()`` the last solve's statistics, as the nlpsol's own."""

    def __init__(self, function: ca.Function) -> None:
        self.function = function

    def __call__(self, **args) -> dict:
        with _sigint_held():
            return self.function(**args)

    def stats(self) -> dict:
        return self.function.stats()


@contextlib.contextmanager
def _sigint_held():
    """Hold SIGINT back from CasADi in the block; raise it again at its end if one came (the
    previous handler runs: Python's default raises KeyboardInterrupt). Only in the main thread
    (Python runs handlers there alone, and CasADi's check sees no signal elsewhere) and while
    SIGINT has a Python-level handler."""
    previous = signal.getsignal(signal.SIGINT) if threading.current_thread() is threading.main_thread() else None
    if previous in (None, signal.SIG_IGN):
        yield
        return
    caught: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        signal.raise_signal(signal.SIGINT)


def ipopt_options(opts: IpoptOptions) -> dict:
    """nlpsol options for IPOPT: quiet, iteration-capped, no time cap."""
    ipopt = {
        "print_level": 0,
        "sb": "yes",
        "max_iter": opts.max_iter,
        "tol": opts.tol,
        "acceptable_tol": opts.acceptable_tol,
        "acceptable_iter": opts.acceptable_iter,
        "constr_viol_tol": opts.constr_viol_tol,
        "acceptable_constr_viol_tol": opts.acceptable_constr_viol_tol,
        "mu_init": opts.mu_init,
        "hessian_approximation": opts.hessian_approximation,
        "linear_solver": opts.linear_solver,
    }
    if opts.warm_start:
        ipopt.update(
            {
                "mu_init": opts.warm_mu_init,
                "warm_start_init_point": "yes",
                "warm_start_bound_push": 1e-6,
                "warm_start_mult_bound_push": 1e-6,
            }
        )
    return {"ipopt": ipopt, "print_time": False, "error_on_fail": False}


def ipopt_solver(name: str, nlp: dict, opts: IpoptOptions) -> Solver:
    """`ca.nlpsol(name, "ipopt", nlp)`, from compiled C when `opts.compiled` and a compiler work."""
    options = ipopt_options(opts)
    library = _compiled(nlp, options) if opts.compiled else None
    return Solver(ca.nlpsol(name, "ipopt", nlp if library is None else str(library), options))


def cache_dir() -> Path:
    return Path(os.environ.get("GUIDEDOG_CACHE", Path.home() / ".cache" / "guidedog")) / "casadi"


def _compiled(nlp: dict, options: dict) -> Path | None:
    """Path of the shared library of the NLP's functions, compiled if not cached."""
    functions = ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    # the Hessian's choice decides which functions the library holds; the rest of the
    # options (iteration caps) do not change it, so both of stage 1's solvers share one
    hessian = options["ipopt"]["hessian_approximation"]
    key = hashlib.sha256(f"{ca.__version__} {CFLAGS} {hessian} {functions.serialize()}".encode()).hexdigest()[:20]
    folder = cache_dir()
    library = folder / f"nlp_{key}.so"
    if library.exists():
        with contextlib.suppress(OSError):
            os.utime(library)
        return library
    compiler = os.environ.get("CC", "cc")
    if shutil.which(compiler) is None:
        warnings.warn(f"no C compiler '{compiler}' on PATH: the MPC runs uncompiled (same results, "
                      "slower); install gcc or set CC", RuntimeWarning, stacklevel=3)
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / ".lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # a second process waits for the first one's build
            if not library.exists():
                _build(nlp, options, library, compiler)
                _prune(folder, keep=library)
    except (OSError, subprocess.CalledProcessError) as err:
        warnings.warn(f"compiling the MPC's NLP failed ({err}): it runs uncompiled (same results, slower)",
                      RuntimeWarning, stacklevel=3)
        return None
    return library


def _build(nlp: dict, options: dict, library: Path, compiler: str) -> None:
    solver = ca.nlpsol("nlp", "ipopt", nlp, options)  # only to generate its functions' C
    with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
        source = Path(tmp) / "nlp.c"
        with contextlib.chdir(tmp):  # casadi writes into the working directory
            solver.generate_dependencies(source.name, {"with_header": False})
        built = Path(tmp) / library.name
        subprocess.run([compiler, *CFLAGS, str(source), "-o", str(built)], check=True, capture_output=True)
        os.replace(built, library)  # atomic: a reader sees no half-written library


def _prune(folder: Path, keep: Path) -> None:
    """Remove the libraries no solver has used for CACHE_DAYS (a loaded one stays mapped)."""
    stale = time.time() - CACHE_DAYS * 86400
    for old in folder.glob("nlp_*.so"):
        with contextlib.suppress(OSError):
            if old != keep and old.stat().st_mtime < stale:
                old.unlink()
