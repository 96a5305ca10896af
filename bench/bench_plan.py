"""POST /plan at its limits, idle and under load: a malformed graph's 422 and the soft budget.

Starts ``hierctl serve`` (real uvicorn, SQLite in a temp dir, one run worker that runs
nothing) with ``HIERCTL_PLAN_WORK_S`` and ``HIERCTL_PLAN_TIMEOUT_S`` from the options and
``HIERCTL_PLAN_WORK_LABELS`` raised, so only the clock cuts a search; then times

* malformed: one graph of each malformed class (an unknown node, a missing edge, an edge
  given twice, no depot, the reserve at the battery, a directed graph given one way): its
  status and latency;
* budget: plans longer than plan_work_s, one exact search past it (16 customers, 1 vehicle:
  minutes unbounded) and DM1's improvement past it (25 customers, 2 vehicles,
  ``improvement_budget`` 10^8): status, ``optimal``, ``bound``, latency and how far past
  plan_work_s the answer came;

idle, then under load: ``--burners`` processes spinning on the CPU beside the server (4: a
load of ≥ 4 on a 2-core machine; the 1-min load average is printed), and the malformed
graphs once more while two long plans hold both plan slots. Writes section ``plan`` of
docs/benchmarks.md (``plan-20-30`` for ``--work-s 20 --timeout-s 30``, the defaults).

    .venv/bin/python bench/bench_plan.py                       # about 3 min
    .venv/bin/python bench/bench_plan.py --work-s 20 --timeout-s 30   # about 6 min
    .venv/bin/python bench/bench_plan.py --repeat 1 --no-write  # quick look
"""

from __future__ import annotations

import argparse
import copy
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench._report import machine_line, write_section  # noqa: E402
from bench.bench_api import start_server  # noqa: E402
from tests.app.plan_bodies import plan_graph  # noqa: E402

BASE = plan_graph(12)


def _edited(change: Callable[[dict[str, Any]], object]) -> dict[str, Any]:
    body = copy.deepcopy(BASE)
    change(body)
    return body


MALFORMED: dict[str, dict[str, Any]] = {
    "edge to an unknown node": _edited(lambda b: b["edges"][3].update(j=99)),
    "missing edge": _edited(lambda b: b["edges"].pop(5)),
    "edge given twice": _edited(lambda b: b["edges"].append(dict(b["edges"][0]))),
    "no depot": _edited(lambda b: b["nodes"].__setitem__(0, {"kind": "customer"})),
    "reserve = battery": {**BASE, "reserve": 100.0},
    "directed, one way": {**BASE, "directed": True},
}
SLOW: dict[str, dict[str, Any]] = {
    "exact search (16 customers, 1 vehicle)": plan_graph(16, fleet_size=1, time_limit=2000.0),
    "improvement (25 customers, 2 vehicles)": {
        **plan_graph(25, fleet_size=2, time_limit=2000.0),
        "settings": {"improvement_budget": 10**8},
    },
}


def post(c: httpx.Client, body: dict[str, Any]) -> tuple[int, float, dict[str, Any]]:
    t0 = time.perf_counter()
    r = c.post("/plan", json=body)
    return r.status_code, time.perf_counter() - t0, r.json()


def malformed(c: httpx.Client, repeat: int) -> dict[str, tuple[set[int], list[float]]]:
    """Status codes and latencies [s] of each malformed graph, ``repeat`` times."""
    out: dict[str, tuple[set[int], list[float]]] = {k: (set(), []) for k in MALFORMED}
    for _ in range(repeat):
        for name, body in MALFORMED.items():
            status, dt, _ = post(c, body)
            out[name][0].add(status)
            out[name][1].append(dt)
    return out


def budget(c: httpx.Client, repeat: int) -> dict[str, list[tuple[int, float, str]]]:
    """(status, latency [s], outcome) of each slow plan, ``repeat`` times."""
    out: dict[str, list[tuple[int, float, str]]] = {k: [] for k in SLOW}
    for _ in range(repeat):
        for name, body in SLOW.items():
            status, dt, js = post(c, body)
            what = (
                f"optimal {str(js['optimal']).lower()}, bound {js['bound']}, "
                f"{js['n_served']} served"
                if status == 200
                else js["detail"]
            )
            out[name].append((status, dt, what))
    return out


def slots_held(c: httpx.Client, url: str, repeat: int) -> dict[str, tuple[set[int], list[float]]]:
    """The malformed graphs while two long plans hold both plan slots."""
    done: list[int] = []

    def hold() -> None:
        with httpx.Client(base_url=f"{url}/api/v1", timeout=120) as h:
            done.append(
                h.post("/plan", json=SLOW["exact search (16 customers, 1 vehicle)"]).status_code
            )

    holders = [threading.Thread(target=hold) for _ in range(2)]
    for t in holders:
        t.start()
    time.sleep(0.5)  # both in their planner processes
    out = malformed(c, repeat)
    for t in holders:
        t.join()
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--work-s", type=float, default=2.0, help="HIERCTL_PLAN_WORK_S")
    ap.add_argument("--timeout-s", type=float, default=10.0, help="HIERCTL_PLAN_TIMEOUT_S")
    ap.add_argument("--burners", type=int, default=4, help="CPU-spinning processes of the load")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    env = {
        "HIERCTL_PLAN_WORK_S": str(args.work_s),
        "HIERCTL_PLAN_TIMEOUT_S": str(args.timeout_s),
        "HIERCTL_PLAN_WORK_LABELS": str(10**9),
    }
    bad: dict[str, dict[str, tuple[set[int], list[float]]]] = {}
    slow: dict[str, dict[str, list[tuple[int, float, str]]]] = {}
    load: dict[str, float] = {}
    burners: list[subprocess.Popen[bytes]] = []
    with tempfile.TemporaryDirectory() as tmp:
        proc, url = start_server(Path(tmp), 1, settings=env)
        try:
            with httpx.Client(base_url=f"{url}/api/v1", timeout=120) as c:
                post(c, plan_graph(3))  # warm-up: the first planner process
                load["idle"] = os.getloadavg()[0]
                bad["idle"] = malformed(c, args.repeat)
                slow["idle"] = budget(c, args.repeat)
                spin = [sys.executable, "-c", "while True: pass"]
                burners = [subprocess.Popen(spin) for _ in range(args.burners)]
                time.sleep(5.0)
                bad["load"] = malformed(c, args.repeat)
                slow["load"] = budget(c, args.repeat)
                bad["load, both slots held"] = slots_held(c, url, 1)
                load["load"] = os.getloadavg()[0]
        finally:
            for b in burners:
                b.kill()
                b.wait()
            proc.terminate()
            proc.wait(timeout=60)

    def codes(s: set[int]) -> str:
        return "/".join(str(x) for x in sorted(s))

    rows_bad = []
    for name in MALFORMED:
        cells = [name]
        for phase in bad:
            st, dts = bad[phase][name]
            cells.append(f"{codes(st)} in {1000 * float(np.median(dts)):.0f} ms "
                         f"(max {1000 * max(dts):.0f})")  # fmt: skip
        rows_bad.append("| " + " | ".join(cells) + " |")
    rows_slow = []
    for phase, series in slow.items():
        for name, tries in series.items():
            dts = [dt for _, dt, _ in tries]
            outcomes = sorted({f"{st}: {what}" for st, _, what in tries})
            rows_slow.append(
                f"| {phase} | {name} | {'; '.join(outcomes)} | {np.median(dts):.2f} "
                f"| {max(dts):.2f} | {max(dts) - args.work_s:+.2f} |"
            )
    loads = ", ".join(f"{k} {v:.1f}" for k, v in load.items())
    md = "\n".join(
        [
            f"## POST /plan at its limits, {args.work_s:g} s / {args.timeout_s:g} s "
            "(bench/bench_plan.py)",
            "",
            machine_line(),
            "",
            "Real uvicorn (`hierctl serve`, 1 server process, SQLite, no runs), "
            f"`HIERCTL_PLAN_WORK_S={args.work_s:g}`, `HIERCTL_PLAN_TIMEOUT_S={args.timeout_s:g}`, "
            "`HIERCTL_PLAN_WORK_LABELS=10^9` (only the clock cuts a search), 2 plan slots. "
            f"'load' = {args.burners} processes spinning on the CPU beside the server; 1-min "
            f"load average at the end of each phase: {loads} (the machine is shared: anything "
            f"above is another job). {args.repeat} {'try' if args.repeat == 1 else 'tries'} of "
            "each request per phase.",
            "",
            "Malformed graphs (12 customers, 2 vehicles): status and median latency; "
            "'both slots held' = while two long plans are computed.",
            "",
            "| graph | " + " | ".join(bad) + " |",
            "|---" * (1 + len(bad)) + "|",
            *rows_bad,
            "",
            f"Plans longer than plan_work_s ({args.work_s:g} s): what came back, latency [s], "
            "and the latest answer's lateness past plan_work_s.",
            "",
            "| phase | plan | answers | p50 | max | max − plan_work_s |",
            "|---|---|---|---|---|---|",
            *rows_slow,
        ]
    )
    print(md)
    if not args.no_write:
        default = (args.work_s, args.timeout_s) == (2.0, 10.0)
        write_section("plan" if default else f"plan-{args.work_s:g}-{args.timeout_s:g}", md)


if __name__ == "__main__":
    main()
