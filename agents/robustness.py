"""The robustness matrix: every controller against every human model (`evaluate.py --human-model all`).

Each model's run is an evaluation of its own (OUT/MODEL/summary.json); the matrix gathers, per
controller and model, the success rate, the episodes' human collisions and stumbles, and the
RCI of the model's run (its paired seeds, against that run's reference rows), and writes them
as robustness_matrix.md and .json, and a heatmap of the success rates, robustness_matrix.png.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from agents.summary import format_number
from guide_env.fileio import atomic_write_json, atomic_write_text

CELL_KEYS = ("success_rate", "human_collisions", "stumbles", "rci", "episodes")


def gather(out: Path, models: list[str], controllers: list[str]) -> dict[str, dict[str, dict[str, Any]]]:
    """controller -> model -> `CELL_KEYS` from OUT/MODEL/summary.json (NaN where a row is missing)."""
    matrix: dict[str, dict[str, dict[str, Any]]] = {c: {} for c in controllers}
    for model in models:
        path = out / model / "summary.json"
        rows = json.loads(path.read_text())["controllers"] if path.exists() else {}
        for c in controllers:
            row = rows.get(c, {})
            matrix[c][model] = {k: _number(row.get(k)) for k in CELL_KEYS}
    return matrix


def _number(x: Any) -> float:
    if isinstance(x, dict):
        x = x.get("mean")
    return float(x) if isinstance(x, (int, float)) else float("nan")


def _outcome(v: dict[str, Any]) -> tuple[str, str]:
    """A cell's success rate and its "human collisions / stumbles", as the table and plot show them."""
    return (format_number(v["success_rate"], 2),
            f"{format_number(v['human_collisions'], 0)} / {format_number(v['stumbles'], 0)}")


def matrix_table(matrix: dict[str, dict[str, dict[str, Any]]], models: list[str]) -> str:
    """The matrix as markdown: a cell is success rate, human collisions / stumbles, RCI (n episodes)."""
    lines = ["Robustness matrix: success rate, episodes' human collisions / stumbles, RCI (n episodes); each "
             "model's column is its own run (OUT/MODEL/summary.md).", "",
             "| controller | " + " | ".join(models) + " |", "| --- |" + " --- |" * len(models)]
    for c, row in matrix.items():
        cells = [", ".join(_outcome(v)) + f", {format_number(v['rci'], 3)} (n = {format_number(v['episodes'], 0)})"
                 for v in (row[m] for m in models)]
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_matrix(matrix: dict[str, dict[str, dict[str, Any]]], models: list[str], path: Path) -> None:
    """Heatmap of the success rates, each cell annotated with its collisions / stumbles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    controllers = list(matrix)
    rate = np.array([[matrix[c][m]["success_rate"] for m in models] for c in controllers])
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(models), 1.2 + 0.55 * len(controllers)))
    im = ax.imshow(np.ma.masked_invalid(rate), vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
    for i, c in enumerate(controllers):
        for j, m in enumerate(models):
            ax.text(j, i, "\n".join(_outcome(matrix[c][m])), ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(models)), models)
    ax.set_yticks(range(len(controllers)), controllers)
    ax.set_xlabel("human model")
    ax.set_title("success rate (human collisions / stumbles)", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.05)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def write_matrix(out: Path, models: list[str], controllers: list[str]) -> str:
    """Gather the models' runs in ``out`` and write the matrix's files there; returns its table."""
    matrix = gather(out, models, controllers)
    table = matrix_table(matrix, models)
    atomic_write_json(out / "robustness_matrix.json", {"models": models, "matrix": matrix})
    atomic_write_text(out / "robustness_matrix.md", table)
    plot_matrix(matrix, models, out / "robustness_matrix.png")
    return table
