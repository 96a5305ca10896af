"""Fig. 5: time vs SOC along one edge over the days, planned (solid) and executed (dashed)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np


def traversals_of(data: dict[str, Any], edge: tuple[int, int]) -> list[dict[str, Any]]:
    """Every traversal of the directed ``edge``, with the executed trace slice attached."""
    out = []
    for d in data["days"]:
        for v in d["vehicles"]:
            for tr in v["traversals"]:
                if (tr["from_node"], tr["to_node"]) == tuple(edge):
                    item = dict(tr)
                    trace = v.get("trace")
                    if trace:
                        sl = slice(tr["trace_start"], tr["trace_end"] + 1)
                        t = np.asarray(trace["t"][sl])
                        item["exec_t"] = (t - t[0]).tolist()
                        item["exec_soc"] = trace["soc"][sl]
                    out.append(item)
    return out


def most_driven(data: dict[str, Any]) -> tuple[int, int] | None:
    """The directed edge driven most often, preferring edges out of the depot (as the
    paper's (0, 20)); ties go to the smaller pair. None if nothing was driven."""
    kinds = data.get("world", {}).get("kinds", [])
    depot = kinds.index("depot") if "depot" in kinds else 0
    counts = Counter(
        (tr["from_node"], tr["to_node"])
        for d in data["days"]
        for v in d["vehicles"]
        for tr in v["traversals"]
    )
    if not counts:
        return None
    return min(counts, key=lambda e: (e[0] != depot, -counts[e], e))


def _pair(edge: Sequence[int]) -> tuple[int, int]:
    """An edge as a pair (a run's JSON gives its focus edge as a list)."""
    i, j = edge
    return i, j


def shown_edge(data: dict[str, Any], edge: Sequence[int]) -> tuple[int, int]:
    """``edge`` if it was driven, else :func:`most_driven` (``edge`` if nothing was)."""
    if traversals_of(data, _pair(edge)):
        return _pair(edge)
    return most_driven(data) or _pair(edge)


def plot(data: dict[str, Any], path: str | Path, edge: tuple[int, int] | None = None) -> Path:
    """Fig. 5 on ``edge`` (default: the run's ``focus_edge``). If that edge was not driven,
    the most driven edge out of the depot stands in, and the title says so."""
    asked = _pair(edge or data["config"]["focus_edge"])
    edge = shown_edge(data, asked)
    trs = traversals_of(data, edge)
    note = ""
    if edge != asked:
        note = f"\n(the focus edge {asked} was not driven: the most driven edge from the depot)"
    fig, ax = plt.subplots(figsize=(8, 5))
    if not trs:
        ax.text(0.5, 0.5, f"edge {edge}: no edge was driven in this run", ha="center",
                transform=ax.transAxes)  # fmt: skip
    cmap = plt.get_cmap("viridis")
    for n, tr in enumerate(trs):
        col = cmap(n / max(len(trs) - 1, 1))
        lab = f"day {tr['day']}"
        ax.plot(tr["plan_t"], tr["plan_soc"], "-", color=col, label=f"{lab} planned")
        if "exec_t" in tr:
            ax.plot(tr["exec_t"], tr["exec_soc"], "--", color=col)
    ax.set_title(f"edge {edge}: planned π0 (solid) and executed (dashed) over the days{note}")
    ax.set_xlabel("time since departure [s]")
    ax.set_ylabel("SOC")
    ax.grid(alpha=0.3)
    if trs:
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
