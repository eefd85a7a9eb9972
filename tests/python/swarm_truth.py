"""The true positions of a launched run, rebuilt from its own files and nothing of ours.

`view-header.json` holds the initial relative positions y_i (the leader starts at the origin);
each line of `rounds.jsonl` gives each mover's true relative position after the round
(`true_after`); the absolute positions are the running sums q_i = q_{i-1} + y_i.
"""

import json
from pathlib import Path


def header(run: Path) -> dict:
    return json.loads((run / "view-header.json").read_text())


def rounds(run: Path) -> list[dict]:
    return [json.loads(l) for l in (run / "rounds.jsonl").read_text().splitlines() if l.strip()]


def absolute(rel: list[list[float]]) -> list[list[float]]:
    out, x, y = [[0.0, 0.0]], 0.0, 0.0
    for dx, dy in rel:
        x, y = x + dx, y + dy
        out.append([x, y])
    return out


def positions(run: Path) -> list[list[list[float]]]:
    """Absolute positions of agents 0..=N: initially, then after each round."""
    rel = [list(p) for p in header(run)["initial_relative"]]
    out = [absolute(rel)]
    for r in rounds(run):
        for m in r["movers"]:
            rel[m["agent"] - 1] = list(m["true_after"])
        out.append(absolute(rel))
    return out
