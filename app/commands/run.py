"""`hierctl run`: the whole hierarchy day after day (the paper's Sec. VI experiment)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from pydantic import ValidationError

from app.commands.checks import bad, output_dir
from app.commands.progress import progress
from sim.config import RunConfig, validation_message
from sim.presets import preset
from sim.results import DayResult, RunResult, to_dict
from sim.worlds import WorldFileError, read_world


def build_config(
    preset_name: str,
    config_file: Path | None,
    overrides: dict[str, Any],
    world_file: Path | None = None,
    warn: bool = True,
) -> RunConfig:
    """Preset, the world file, the config file, the command-line options; errors as
    BadParameter. ``warn``: print the world file's warnings (once per command)."""
    try:
        cfg = preset(preset_name)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    if world_file is not None:
        cfg = with_world_file(cfg, world_file, warn)
    if config_file is not None:
        cfg = _from_file(config_file, cfg)
    try:
        return cfg.with_overrides(**{k: v for k, v in overrides.items() if v is not None})
    except ValidationError as e:
        raise typer.BadParameter(validation_message(e)) from None
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None


def with_world_file(cfg: RunConfig, path: Path, warn: bool = True) -> RunConfig:
    """``cfg`` on the world of ``path`` (world file, .evrp or E-VRPTW); warnings to stderr."""
    try:
        source = read_world(path)
        cfg = cfg.with_overrides(world=source.config)
    except WorldFileError as e:
        raise bad("--world", str(e)) from None
    except ValidationError as e:
        raise bad("--world", f"{path}: {validation_message(e)}") from None
    for warning in source.warnings if warn else ():
        typer.echo(f"{path}: {warning}", err=True)
    return cfg


def _from_file(path: Path, base: RunConfig) -> RunConfig:
    """``base`` overridden by the file; every error names the file and what is wrong there."""
    try:
        return RunConfig.from_file(path, base=base)
    except ValidationError as e:
        raise bad("--config", f"{path}: {validation_message(e)}") from None
    except ValueError as e:  # read_config_file's messages start with the path
        raise bad("--config", str(e)) from None


WORLD_OPTION = typer.Option(
    "--world",
    help="World file (TOML/JSON), CEC-12 .evrp or E-VRPTW instance: its nodes and parameters "
    "replace the preset's world; --config and the options still apply (docs/world.md).",
)


def run_with_progress(cfg: RunConfig, label: str = "days") -> RunResult:
    from sim.engine import Engine

    with progress(cfg.days, label) as step:

        def tick(day: DayResult) -> None:
            step(
                f"day {day.day}, served {day.customers_served}/{day.customers_planned}"
                + (f", {day.failures} failed" if day.failures else "")
            )

        return Engine(cfg, tick).run()


def day_table(result: RunResult) -> str:
    """One row per day: customers served per vehicle, planned/actual min SOC, failures."""
    lines = [
        f"{'day':>3} {'served/planned per vehicle':<28} {'min SOC plan':>12} "
        f"{'min SOC act':>11} {'fail':<12} {'re-plans':>8}"
    ]
    for d in result.days:
        sp = " ".join(f"{v.customers_served}/{v.customers_planned}" for v in d.vehicles)
        # + 0.0 after rounding: a plan that ends at SOC -1e-15 prints as 0.0, not -0.0
        plan = round(min(v.min_soc_planned for v in d.vehicles), 1) + 0.0
        act = round(min(v.min_soc_actual for v in d.vehicles), 1) + 0.0
        fails = ",".join(
            f"v{v.vehicle}:" + ("strand" if v.stranded else "late" if v.late else "lost")
            for v in d.vehicles
            if v.failed
        )
        rp = sum(v.replans for v in d.vehicles)
        lines.append(f"{d.day:>3} {sp:<28} {plan:>12.1f} {act:>11.1f} {fails or '-':<12} {rp:>8}")
    return "\n".join(lines)


def timing_line(result: RunResult) -> str:
    t = result.timing
    return (
        f"wall {t.wall_s:.1f} s (Level 0 {t.level0_s:.1f} s, Level 1 {t.level1_s:.1f} s, "
        f"plant {t.plant_s:.1f} s, engine {t.engine_s:.1f} s); {t.control_steps} control "
        f"steps; real-time factor {t.real_time_factor:.0f}×"
    )


def write_outputs(
    result: RunResult, out: Path, figures: bool = True, data: dict[str, Any] | None = None
) -> list[Path]:
    """results.json and (unless ``figures`` is off) the figures into ``out`` (checked by
    ``output_dir`` before the run). The run is serialised once (``data``: already
    serialised by the caller), for the file and the figures alike: on a 20-day run each
    :func:`to_dict` costs about a second (bench/bench_cli_outputs.py)."""
    from sim.figures import save_all

    out.mkdir(parents=True, exist_ok=True)
    data = to_dict(result) if data is None else data
    path = out / "results.json"
    path.write_text(json.dumps(data, separators=(",", ":")))
    return [path, *(save_all(data, out) if figures else [])]


def run(
    preset_name: Annotated[str, typer.Option("--preset", help="Named preset (paper, small).")] = (
        "paper"
    ),
    config: Annotated[
        Path | None, typer.Option("--config", help="JSON/TOML file overriding the preset.")
    ] = None,
    world: Annotated[Path | None, WORLD_OPTION] = None,
    days: Annotated[int | None, typer.Option(help="Days to simulate.")] = None,
    pe: Annotated[float | None, typer.Option("--pe", help="Confidence P_E of eq. (pe).")] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of the world and daily α.")] = None,
    replan: Annotated[
        str | None, typer.Option(help="Re-planning mode: never or on_divergence.")
    ] = None,
    focus_edge: Annotated[
        str | None,
        typer.Option(
            help="Edge 'i,j' of the Fig. 5 plot (default: the depot and the last customer, 0,20 "
            "in the paper preset)."
        ),
    ] = None,
    out: Annotated[Path, typer.Option(help="Output directory (results.json, PNGs).")] = Path(
        "out/run"
    ),
    figures: Annotated[
        bool, typer.Option("--figures/--no-figures", help="Draw Fig. 3, 4 and 5 (PNGs).")
    ] = True,
) -> None:
    """Run the hierarchy day after day; print a table per day, write results.json and figures."""
    fe = None
    if focus_edge is not None:
        try:
            i, j = (int(p) for p in focus_edge.split(","))
        except ValueError:
            raise typer.BadParameter(f"focus-edge: need 'i,j', got {focus_edge!r}") from None
        fe = (i, j)
    cfg = build_config(
        preset_name,
        config,
        {"days": days, "p_e": pe, "seed": seed, "replan": replan, "focus_edge": fe},
        world,
    )
    output_dir(out)  # before simulating: a bad --out must not cost the run
    w = cfg.world

    def count(n: int, what: str) -> str:
        return f"{n} {what}{'' if n == 1 else 's'}"

    typer.echo(
        f"{count(w.n_customers, 'customer')}, {count(w.n_chargers, 'charger')}, "
        f"{count(w.n_vehicles, 'vehicle')} "
        + (f"on a {w.grid_size:g} m grid" if w.layout is None else "on the world file's layout")
        + ", time limit "
        f"{w.time_limit:g} s; P_E {cfg.p_e:g}, seed {cfg.seed}, re-plan {cfg.replan}, "
        f"{count(cfg.days, 'day')}"
    )
    try:
        result = run_with_progress(cfg)
    except KeyboardInterrupt:
        typer.echo("interrupted; nothing written", err=True)
        raise typer.Exit(130) from None
    typer.echo(day_table(result))
    typer.echo(timing_line(result))
    for p in write_outputs(result, out, figures):
        typer.echo(f"wrote {p}")
