"""`hierctl edge`: drive one edge repeatedly with Level 0 (the paper's Fig. 5 experiment)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from pydantic import ValidationError

from app.commands.checks import bad, output_file
from sim.edge_experiment import EdgeConfigError, EdgeExperimentConfig, run_edge_experiment


def _flags(it: dict[str, Any]) -> str:
    return (
        ("D" if it["deadline_violated"] else "")
        + ("S" if it["soc_violated"] else "")
        + ("R" if it["soc_relaxed"] else "")
    )


# config fields whose option is not --<field with dashes>
_OPTIONS = {
    "alpha": "--alpha / --alpha-high",
    "reach": "--length / --v-max",
    "time_budget": "--deadline",
    "horizon": "-N",
}


def _option(field: str) -> str:
    return _OPTIONS.get(field, f"--{field.replace('_', '-')}")


def edge(
    length: Annotated[float, typer.Option(help="Edge length, start to goal node (m).")] = 50.0,
    heading: Annotated[
        float, typer.Option(help="Initial heading relative to the edge direction (rad).")
    ] = 0.0,
    v_max: Annotated[float, typer.Option(help="Speed limit V_max of the edge (m/s).")] = 8.0,
    alpha: Annotated[float, typer.Option(help="True energy rate α (fixed).")] = 0.3,
    alpha_high: Annotated[
        float | None, typer.Option(help="If set, α ~ U(alpha, alpha_high) anew per iteration.")
    ] = None,
    iterations: Annotated[int, typer.Option(help="Traversals of the edge.")] = 6,
    horizon: Annotated[int, typer.Option("--horizon", "-N", help="LMPC horizon N.")] = 10,
    soc_start: Annotated[float, typer.Option(help="SOC at departure.")] = 100.0,
    soc_ref: Annotated[float, typer.Option(help="SOC_ref required at the goal.")] = 50.0,
    deadline: Annotated[
        float | None, typer.Option(help="Time budget k_ref of the edge in s (default: none).")
    ] = None,
    backend: Annotated[str, typer.Option(help="LMPC back end: rti or ipopt.")] = "rti",
    qp_solver: Annotated[str, typer.Option(help="QP solver of rti: qpoases, osqp, proxqp.")] = (
        "qpoases"
    ),
    seed: Annotated[int, typer.Option(help="Seed of the α draws.")] = 0,
    json_path: Annotated[
        Path | None, typer.Option("--json", help="Write figures and traces to this JSON file.")
    ] = None,
) -> None:
    """Drive one edge repeatedly on the true plant and print a table per iteration."""
    try:
        hi = alpha if alpha_high is None else alpha_high
        cfg = EdgeExperimentConfig.with_level0(
            {"horizon": horizon, "backend": backend, "qp_solver": qp_solver},
            length=length,
            heading=heading,
            v_max=v_max,
            alpha=(alpha, hi),
            iterations=iterations,
            soc_start=soc_start,
            soc_ref=soc_ref,
            time_budget=deadline,
            seed=seed,
        )
    except ValidationError as e:
        err = e.errors()[0]
        if not err["loc"]:  # a check across Level 0 settings names no single option
            raise typer.BadParameter(str(err["msg"])) from None
        raise bad(_option(str(err["loc"][0])), str(err["msg"])) from None
    except EdgeConfigError as e:
        raise bad(_option(e.field), e.reason) from None
    if json_path is not None:
        output_file(json_path, "--json")  # before driving: a bad path must not cost the run
    t_min = cfg.analytic_min_time
    typer.echo(
        f"edge {length:g} m, V_max {v_max:g} m/s, heading {heading:g} rad; "
        f"analytic bang-bang minimum {t_min:.2f} s"
    )
    try:
        res = run_edge_experiment(cfg)
    except KeyboardInterrupt:
        typer.echo("interrupted; nothing written", err=True)
        raise typer.Exit(130) from None
    head = (
        f"{'it':>3} {'α':>6} {'α̂':>6} {'exec T':>7} {'/T_min':>6} {'plan T':>7} {'energy':>7} "
        f"{'plan E':>7} {'SOC arr':>7} {'ms med':>7} {'ms max':>7} {'fb':>3} {'arr':>6}"
    )
    typer.echo(head)
    for it in res["iterations"]:
        # a traversal that never reached the node has no time to compare with T_min
        ratio = f"{it['executed_time'] / t_min:.3f}" if t_min > 0 and it["arrived"] else "-"
        arrival = "yes" if it["arrived"] else "strand" if it["stranded"] else "NO"
        typer.echo(
            f"{it['iteration']:>3} {it['alpha_true']:>6.3f} {it['alpha_hat']:>6.3f} "
            f"{it['executed_time']:>7.2f} {ratio:>6} {it['planned_time']:>7.2f} "
            f"{it['executed_energy']:>7.2f} {it['planned_energy']:>7.2f} "
            f"{it['soc_arrival']:>7.2f} {it['solve_ms_median']:>7.3f} {it['solve_ms_max']:>7.2f} "
            f"{it['fallbacks']:>3} {arrival:>6} {_flags(it)}"
        )
    typer.echo("arr: strand = the battery ran empty on the edge")
    typer.echo(
        "flags: D = batch plan misses the deadline, S = the plan does not meet SOC_ref "
        "(out of reach under α̂, or the batch solve failed), R = planned without the SOC row "
        "(out of reach, or its solve failed)"
    )
    if json_path is not None:
        json_path.write_text(json.dumps(res))
        typer.echo(f"wrote {json_path}")
