"""Demonstration generation as Ray tasks on a local instance with two workers."""

from __future__ import annotations

import numpy as np
import pytest

from agents.demos import generate, load_demos, plan_jobs

SHORT = {"episode": {"time_limit": 1.0, "time_per_metre": 0.0}}


@pytest.mark.slow
def test_generation_on_local_ray_with_two_workers(tmp_path):
    ray = pytest.importorskip("ray")
    jobs = plan_jobs(["corridor", "l_turn"], 2, (0, 100), np.random.default_rng(1), expert="baseline", env_kwargs=SHORT)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        generate(tmp_path, jobs, workers=2, use_ray=True)
    finally:
        ray.shutdown()
    d = load_demos(tmp_path)
    assert sorted(m["scenario"] for m in d.meta) == ["corridor", "l_turn"]
    assert len(d) == 40
