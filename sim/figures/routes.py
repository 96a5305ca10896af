"""Fig. 3: the routes planned on day 1 and on the last day."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

_KIND_STYLE = {"depot": ("red", "s", "depot"), "customer": ("tab:blue", "o", "customer"),
               "charger": ("green", "^", "charger")}  # fmt: skip
_VEHICLE_COLOURS = ["tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"]


def _label_offset(pos: np.ndarray, i: int, points: float = 9.0) -> tuple[float, float]:
    """Where node i's label goes (offset points): away from its nearest neighbour, so the
    labels of two close nodes (a charger next to a customer) do not print on each other."""
    d = pos - pos[i]
    dist = np.hypot(d[:, 0], d[:, 1])
    dist[i] = np.inf
    j = int(np.argmin(dist)) if len(pos) > 1 else i
    away = -d[j] / dist[j] if j != i and dist[j] > 0 else np.array([1.0, 1.0]) / np.sqrt(2)
    return float(points * away[0]), float(points * away[1])


def _panel(ax: Axes, data: dict[str, Any], day: dict[str, Any]) -> None:
    pos = np.asarray(data["world"]["positions"])
    kinds = data["world"]["kinds"]
    for v in day["vehicles"]:
        nodes = v["plans"][0]["nodes"]
        c = _VEHICLE_COLOURS[v["vehicle"] % len(_VEHICLE_COLOURS)]
        label = f"vehicle {v['vehicle']}: {v['customers_planned']} customers"
        ax.plot(pos[nodes, 0], pos[nodes, 1], "-", color=c, lw=1.5, label=label)
        tr = v.get("trace")
        if tr:
            ax.plot(tr["z"], tr["y"], ":", color=c, lw=0.8)
    for kind, (col, mk, lab) in _KIND_STYLE.items():
        idx = [i for i, k in enumerate(kinds) if k == kind]
        ax.scatter(pos[idx, 0], pos[idx, 1], c=col, marker=mk, s=40, zorder=3, label=lab)
    for i, (x, y) in enumerate(pos):
        ax.annotate(str(i), (x, y), textcoords="offset points", xytext=_label_offset(pos, i),
                    fontsize=7, ha="center", va="center")  # fmt: skip
    ax.set_title(f"day {day['day']}: planned tours (solid), driven paths (dotted)")
    ax.set_aspect("equal")
    ax.set_xlabel("z [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, loc="best")


def plot(data: dict[str, Any], path: str | Path) -> Path:
    days = data["days"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 6))
    _panel(axes[0], data, days[0])
    _panel(axes[1], data, days[-1])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
