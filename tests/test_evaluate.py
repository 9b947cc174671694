"""evaluate.py end to end on a tiny run: every output file, then a resume that runs nothing."""

from __future__ import annotations

import json

import evaluate


def test_tiny_run_writes_everything_and_resumes(tmp_path, capsys):
    out = tmp_path / "eval"
    argv = ["--controllers", "mpc,baseline", "--scenario", "corridor", "--episodes", "1", "--seed", "0",
            "--workers", "2", "--out", str(out)]
    assert evaluate.main(argv) == 0
    for name in ("summary.json", "summary.md", "episodes.jsonl"):
        assert (out / name).stat().st_size > 0
    lines = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert sorted(d["controller"] for d in lines) == ["baseline", "mpc"]
    mpc = next(d for d in lines if d["controller"] == "mpc")
    assert mpc["metrics_identification"] and mpc["metrics_guidance"]  # the identification split
    assert mpc["controller_stats"]["identification_end_t"] > 0
    assert sorted(p.name for p in (out / "series").glob("*.npz")) == ["baseline__0.npz", "mpc__0.npz"]
    plots = sorted(p.name for p in (out / "plots").glob("*.png"))
    assert plots == ["force_baseline.png", "force_mpc.png", "trajectory_baseline.png", "trajectory_mpc.png"]
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["controllers"]) >= {"mpc", "baseline"}
    capsys.readouterr()

    assert evaluate.main(argv) == 0
    assert "resuming: 2 episodes already in" in capsys.readouterr().out
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 2
