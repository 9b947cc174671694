import pytest

from agents.curves import PANELS, plot_learning_curves, read_scalars


def _log(folder, tags, steps=20):
    from torch.utils.tensorboard import SummaryWriter

    w = SummaryWriter(str(folder))
    for step in range(steps):
        for tag in tags:
            w.add_scalar(tag, 1.0 / (step + 1), step * 100)
    w.close()


def test_curves_join_resumed_runs_and_skip_other_names(tmp_path):
    tags = [f"episode/{k}" for k in PANELS if k != "success"] + ["episode/success_corridor", "ref/mpc_F_dot_rms"]
    _log(tmp_path / "tb" / "ppo_1", tags)
    _log(tmp_path / "tb" / "ppo_2", ["episode/F_dot_rms"], steps=5)
    _log(tmp_path / "tb" / "ppo_scratch_1", ["episode/F_dot_rms"], steps=3)
    series = read_scalars(tmp_path / "tb", "ppo")
    steps, _ = series["episode/F_dot_rms"]
    assert len(steps) == 25 and list(steps) == sorted(steps)
    out = plot_learning_curves(tmp_path)
    assert out == tmp_path / "ppo_learning_curves.png" and out.read_bytes()[:4] == b"\x89PNG"


def test_no_episodes_yet_is_a_clear_error(tmp_path):
    (tmp_path / "tb").mkdir()
    with pytest.raises(ValueError, match="no finished ppo episodes"):
        plot_learning_curves(tmp_path)


def test_many_training_scenarios_plot_the_overall_success():
    """Seventeen scenarios' lines would bury the panel under its legend: it shows their overall rate."""
    from agents.curves import MAX_SUCCESS_LINES, _success_tags

    few = {f"episode/success_s{i}": None for i in range(MAX_SUCCESS_LINES)} | {"episode/success": None}
    assert _success_tags(few) == [f"episode/success_s{i}" for i in range(MAX_SUCCESS_LINES)]
    many = {f"episode/success_s{i}": None for i in range(17)} | {"episode/success": None}
    assert _success_tags(many) == ["episode/success"]
