"""The compiled NLP functions are a pure speed-up: same plans, stale libraries pruned, and a missing compiler is no error."""

import dataclasses
import os
import shutil

import numpy as np
import pytest

from mpc_baseline.params import default_mpc_config
from mpc_baseline.robot_mpc import RobotMPC


def robot_mpc(compiled: bool) -> RobotMPC:
    p = default_mpc_config().robot
    return RobotMPC(dataclasses.replace(p, ipopt=dataclasses.replace(p.ipopt, compiled=compiled)))


def plan_before_wall(mpc: RobotMPC):
    ref = np.column_stack([np.linspace(0, 0.6, 11), np.zeros(11), np.zeros(11)])
    wall = np.column_stack([np.full(20, 1.2), np.linspace(-1, 1, 20)])
    return mpc.solve(np.zeros(3), ref, wall, True, u_prev=np.array([0.3, 0.0, 0.0]))


@pytest.mark.slow
@pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None, reason="no C compiler")
def test_compiled_solver_gives_the_same_plan_as_the_virtual_machine(tmp_path, monkeypatch):
    monkeypatch.setenv("GUIDEDOG_CACHE", str(tmp_path))
    stale = tmp_path / "casadi" / "nlp_unused.so"  # a library of a problem no longer built
    stale.parent.mkdir()
    stale.touch()
    os.utime(stale, (0, 0))
    plain, compiled = plan_before_wall(robot_mpc(False)), plan_before_wall(robot_mpc(True))
    assert list((tmp_path / "casadi").glob("nlp_*.so")), "nothing was compiled"
    assert not stale.exists(), "the build kept a library unused for CACHE_DAYS"
    assert plain.success and compiled.success
    np.testing.assert_array_equal(plain.u, compiled.u)
    np.testing.assert_array_equal(plain.x, compiled.x)


def test_no_compiler_falls_back_with_a_warning(tmp_path, monkeypatch):
    monkeypatch.setenv("GUIDEDOG_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-compiler")
    with pytest.warns(RuntimeWarning, match="uncompiled"):
        mpc = robot_mpc(True)
    assert plan_before_wall(mpc).success
    assert not list((tmp_path / "casadi").glob("*.so"))


# a solve loop on an NLP slow enough (~0.3 s a solve) that a signal lands inside IPOPT
_SOLVE_LOOP = """
import signal, sys
import casadi as ca
import dataclasses
from mpc_baseline.params import default_mpc_config
from mpc_baseline.solver import ipopt_solver
signal.signal(signal.SIGINT, signal.default_int_handler)  # a background shell may have it ignored
x = ca.SX.sym("x", 400)
nlp = {"x": x, "f": ca.sum1(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2), "g": ca.sum1(x ** 2)}
solver = ipopt_solver("slow", nlp, dataclasses.replace(default_mpc_config().human.ipopt, max_iter=3000, warm_start=False,
                                                       compiled=False))
print("solving", flush=True)
while True:
    solver(x0=[-1.2] * 400, lbg=0, ubg=400)
    print(solver.stats()["return_status"], flush=True)
"""


def test_ctrl_c_inside_a_solve_raises_keyboard_interrupt():
    """CasADi catches a KeyboardInterrupt raised inside IPOPT's callbacks and reports a failed
    solve; the wrapper raises it again, so a process that gets SIGINT mid-solve ends."""
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    child = subprocess.Popen([sys.executable, "-c", _SOLVE_LOOP], cwd=root, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "solving"
        time.sleep(1.0)  # a few solves in
        os.kill(child.pid, signal.SIGINT)
        out, err = child.communicate(timeout=60)
    finally:
        child.kill()
    assert child.returncode != 0 and "KeyboardInterrupt" in err, (out, err)
    assert "NonIpopt_Exception_Thrown" not in out  # CasADi never saw the signal
