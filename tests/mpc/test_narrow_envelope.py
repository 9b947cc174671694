"""bench/narrow_envelope.py's arithmetic: the manoeuvre's force rate and the tables it prints."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

import narrow_envelope as bench  # noqa: E402

DT = 0.05


def test_the_manoeuvre_is_each_planned_stop_and_the_pull_after_it():
    """A force that changes only during a stop and within RESTART_S after it has all its rate in
    the manoeuvre; a change later belongs to the rest."""
    n = 400
    stopped = np.zeros(n)
    stopped[100:140] = 1.0
    rate = np.zeros(n)
    after = 140 + int(round(bench.RESTART_S / DT))
    rate[120:after] = 10.0  # N/s: through the stop and the restart
    force = np.concatenate([[5.0], 5.0 + np.cumsum(rate) * DT])
    manoeuvre, rest = bench.force_rate_split(force, stopped, DT)
    assert manoeuvre == pytest.approx(10.0 * math.sqrt((after - 120) / (after - 100)))
    assert rest == pytest.approx(0.0, abs=1e-9)
    rate[300] = 20.0
    force = np.concatenate([[5.0], 5.0 + np.cumsum(rate) * DT])
    assert bench.force_rate_split(force, stopped, DT)[1] == pytest.approx(20.0 / math.sqrt(n - (after - 100)))


def test_no_stop_leaves_the_manoeuvre_undefined():
    force = np.linspace(0.0, 10.0, 101)
    manoeuvre, rest = bench.force_rate_split(force, np.zeros(100), 0.1)
    assert math.isnan(manoeuvre) and rest == pytest.approx(1.0)


def test_the_tables_show_each_cell_and_its_n():
    """Every case of a run is in the tables, with its n where a run was cut short (the suite's
    table has an n column)."""
    rows = [{"case": c, "seed": s, "success": s == 0, "time_to_goal": 20.0 if s == 0 else math.nan,
             "n_state_changes": 6.0, "stops": 2.0, "planned_stops": 1.0, "human_collisions": 0.0,
             "rope_contacts": float(s == 1), "F_dot_rms": 9.0, "F_dot_rms_manoeuvre": 12.0, "F_dot_rms_rest": 8.0}
            for c in bench.cases() for s in range(2)]
    summary = bench.summarise(rows[:-1], bench.cases(), {"u_turn": (1, True), "bend_1.0_1.0": None})
    text = bench.tables({"mpc": summary}, 2)
    assert "| from 1.0 | 0.50 / 20 s, 6.0 changes, 2.0 stops, 1 with a rope contact |" in text
    assert "| u_turn | mpc | 0.50 / 20 s | 0 / 1 | 6.0 | 1.0 planned, 2.0 in all (A*: 1, gentle) | 12.0 | 8.0 | 2 |" in text
    assert "| pillar_0.9 | mpc | 1.00 / 20 s | 0 / 0 | 6.0 | 1.0 planned, 2.0 in all | 12.0 | 8.0 | 1 |" in text
    assert "| 0.50 / 20 s, 6.0 changes, 2.0 stops (A*: none), 1 with a rope contact |" in text
    short = bench.tables({"mpc": bench.summarise([r for r in rows if r["case"] != "bend_1.0_1.0" or r["seed"] == 0],
                                                 bench.cases(), {})}, 2)
    assert "(n = 1)" in short.split("| from 1.0 |")[1].split("\n")[0]


def test_each_controller_has_its_grids_and_a_row_per_suite_case():
    """With two controllers the suite table holds a row of each, next to each other, and each
    has its own grids; an episode log written before --controllers counts as the MPC's."""
    row = {"case": "u_turn", "seed": 0, "success": True, "time_to_goal": 30.0, "n_state_changes": 8.0, "stops": 1.0,
           "planned_stops": 1.0, "human_collisions": 0.0, "rope_contacts": 0.0, "F_dot_rms": 9.0,
           "F_dot_rms_manoeuvre": 12.0, "F_dot_rms_rest": 8.0}
    learned = {**row, "success": False, "time_to_goal": math.nan, "planned_stops": 0.0, "F_dot_rms_manoeuvre": math.nan}
    text = bench.tables({"mpc": bench.summarise([row], ["u_turn"], {}),
                         "ppo": bench.summarise([learned], ["u_turn"], {})}, 1)
    assert text.count("success rate / mean time to goal") == 2
    assert "| u_turn | mpc | 1.00 / 30 s |" in text
    assert "| u_turn | ppo | 0.00 / - | 0 / 0 | 8.0 | 0.0 planned, 1.0 in all | - | 8.0 | 1 |" in text
    assert text.index("| u_turn | mpc |") < text.index("| u_turn | ppo |") < text.index("| pillar_0.9 | mpc |")


def test_an_old_episode_log_is_the_mpcs(tmp_path):
    log = tmp_path / "episodes.jsonl"
    log.write_text('{"case": "u_turn", "seed": 2, "success": true}\n{"case": "u_turn", "se')
    assert list(bench.load_done(log)) == [("mpc", "u_turn", 2)]


def test_an_unknown_controller_is_refused(capsys):
    with pytest.raises(SystemExit):
        bench.parse_args(["--controllers", "mpc,nosuch"])
    assert "nosuch" in capsys.readouterr().err
