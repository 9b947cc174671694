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
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca

from .params import IpoptOptions

CFLAGS = ("-O1", "-fPIC", "-shared")  # -O1: -O2 compiles 1.6x longer for no measurable gain
CACHE_DAYS = 30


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


def ipopt_solver(name: str, nlp: dict, opts: IpoptOptions) -> ca.Function:
    """`ca.nlpsol(name, "ipopt", nlp)`, from compiled C when `opts.compiled` and a compiler work."""
    options = ipopt_options(opts)
    library = _compiled(nlp, options) if opts.compiled else None
    return ca.nlpsol(name, "ipopt", nlp if library is None else str(library), options)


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
