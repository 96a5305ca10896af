"""The CLI's fixed cost after a run: results.json and the figures, old path against new.

Run: .venv/bin/python -m bench.bench_cli_outputs [DAYS] [ROUNDS]   (section `cli-outputs`)

One paper run (P_E 0.95, DAYS days, traces recorded) is simulated once; then, alternately in
this process, ROUNDS times each: the path before (``save_json`` and ``save_all(to_dict(...))``:
the run serialised twice), ``write_outputs`` (serialised once) and ``write_outputs`` with
``--no-figures``. Reported: the median CPU of each, the ratios, the size of results.json,
and whether every path wrote the same results.json bytes.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from app.commands.run import write_outputs
from bench._report import machine_line, write_section
from sim.engine import run
from sim.figures import save_all
from sim.presets import preset
from sim.results import RunResult, save_json, to_dict


def _before(res: RunResult, out: Path) -> None:
    save_json(res, out / "results.json")
    save_all(to_dict(res), out)


def main(days: int = 20, rounds: int = 3) -> None:
    res = run(preset("paper").with_overrides(days=days))
    paths = {
        "before (serialised twice)": lambda out: _before(res, out),
        "write_outputs": lambda out: write_outputs(res, out),
        "write_outputs --no-figures": lambda out: write_outputs(res, out, figures=False),
    }
    cpu: dict[str, list[float]] = {k: [] for k in paths}
    files: dict[str, bytes] = {}
    for _ in range(rounds):
        for name, fn in paths.items():
            with tempfile.TemporaryDirectory() as tmp:
                out = Path(tmp)
                t0 = time.process_time()
                fn(out)
                cpu[name].append(time.process_time() - t0)
                files[name] = (out / "results.json").read_bytes()
            print(f"{name}: {cpu[name][-1]:.2f} s CPU", flush=True)
    base = statistics.median(cpu["before (serialised twice)"])
    same = len(set(files.values())) == 1
    size = len(next(iter(files.values()))) / 1e6
    lines = [
        "## The CLI's fixed cost: results.json and figures (bench/bench_cli_outputs.py)",
        "",
        machine_line(),
        "",
        f"One `paper` run, P_E 0.95, {days} days, traces recorded (results.json {size:.1f} MB); "
        f"each way of writing its outputs {rounds} times, alternately, in one process; median "
        "CPU. The same results.json bytes from every path: "
        f"{'yes' if same else 'NO'}.",
        "",
        "| outputs | CPU [s] (median) | rounds [s] | against before |",
        "|---|---|---|---|",
    ]
    for name, xs in cpu.items():
        med = statistics.median(xs)
        each = ", ".join(f"{x:.2f}" for x in xs)
        lines.append(f"| {name} | {med:.2f} | {each} | {med / base:.2f} |")
    text = "\n".join(lines)
    print(text)
    write_section("cli-outputs", text)


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
