"""The ``contactbench`` command."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from contactbench import __version__
from contactbench.console import fail, make_console, requires_extra

app = typer.Typer(help="contactbench: contact-rich manipulation benchmark.",
                  no_args_is_help=True, add_completion=False)
bench_app = typer.Typer(help="Speed and quality benchmarks.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


def _register_subapps() -> None:
    from contactbench.datasets.cli import dataset_app
    from contactbench.leaderboard.cli import leaderboard_app

    app.add_typer(dataset_app, name="dataset")
    app.add_typer(leaderboard_app, name="leaderboard")


_register_subapps()
# Tables stay readable when piped (rich falls back to 80 columns otherwise).
console = make_console(120)


def _version(value: bool) -> None:
    if value:
        console.print(f"contactbench {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """contactbench: contact-rich manipulation benchmark."""




def registered_env_ids() -> list[str]:
    """Env ids in Gymnasium's registry under the ``contactbench/`` namespace."""
    import gymnasium

    return sorted(k for k in gymnasium.registry if k.startswith("contactbench/"))


@app.command()
def envs() -> None:
    """List the registered environment ids with their step limits and summaries."""
    from contactbench.envs.registry import REGISTRY

    ids = registered_env_ids()
    if not ids:
        console.print("No contactbench environments are registered in this version.")
        return
    table = Table(title="contactbench environments")
    for col in ("id", "max steps", "task"):
        table.add_column(col)
    for env_id in ids:
        entry = REGISTRY[env_id]
        table.add_row(env_id, str(entry.max_episode_steps), entry.summary)
    console.print(table)


@bench_app.command("geometry")
def bench_geometry(
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the figures here.")]
    = None,
    assets_dir: Annotated[Path | None, typer.Option(
        "--assets-dir", envvar="CONTACTBENCH_ASSETS_DIR",
        help="STOCS-3D assets folder; adds its scanned meshes to the table.")] = None,
    speed: Annotated[bool, typer.Option(help="Run the speed figures.")] = True,
    repeats: Annotated[int, typer.Option(min=1, help="Timing repeats (best is kept).")] = 3,
    assets: Annotated[str | None, typer.Option(
        help="Comma-separated asset names for the table (default: the whole library).")] = None,
    open_surfaces: Annotated[bool, typer.Option(
        help="Also measure SDFs of open scans (closed meshes without their undersides) "
             "against the closed meshes' exact SDF.")] = False,
) -> None:
    """SDF build, query and oracle speed, and per-asset SDF accuracy."""
    from rich.progress import Progress

    from contactbench.geometry import benchmark as gb
    from contactbench.geometry.assets import list_assets

    names = list_assets()
    if assets is not None:
        names = [n.strip() for n in assets.split(",") if n.strip()]
    elif assets_dir is not None:
        names += [f"stocs3d:{n}" for n in ("cube", "sphere", "mustard", "drug", "shoe", "tool")]
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("assets", total=len(names))

        def step(name: str) -> None:
            progress.update(task, advance=1, description=f"asset {name}")

        try:
            rows = gb.asset_table(names, assets_dir=str(assets_dir) if assets_dir else None,
                                  progress=step)
        except ValueError as exc:
            progress.stop()
            fail(str(exc))
        result = None
        if speed:
            progress.update(task, description="speed figures")
            result = gb.speed_benchmark(repeats=repeats)
        open_rows = None
        if open_surfaces:
            progress.update(task, description="open scans")
            open_rows = gb.open_surface_accuracy(
                progress=lambda what: progress.update(task, description=f"open scan {what}"))

    table = Table(title="Asset library: point clouds and SDFs (SDF error vs trimesh's exact "
                        "distance, within 5 mm of the surface)")
    for col in ("asset", "faces", "size mm", "cloud pts @ mm", "SDF corners @ mm", "build s",
                "err p50 / max mm"):
        table.add_column(col, justify="left" if col == "asset" else "right", no_wrap=True)
    for r in rows:
        table.add_row(r.name, f"{r.faces:,}", "x".join(f"{e:.0f}" for e in r.extents_mm),
                      f"{r.cloud_points:,} @ {r.cloud_resolution_mm:.2g}",
                      f"{r.sdf_corners:,} @ {r.sdf_resolution_mm:.2g}", f"{r.sdf_build_s:.2f}",
                      f"{r.sdf_median_err_mm:.3f} / {r.sdf_max_err_mm:.3f}")
    console.print(table)
    if result is not None:
        st = Table(title="Geometry speed (one core), each against a reference in the same run")
        for col in ("figure", "contactbench", "reference", "ratio", "floor"):
            st.add_column(col, justify="left" if col == "figure" else "right")
        st.add_row(f"sdf_build_s ({result.sdf_build_faces:,} faces, 2 mm)",
                   f"{result.sdf_build_s:.2f} s",
                   f"{result.sdf_build_reference_s:.1f} s (trimesh, extrapolated)",
                   f"{result.sdf_build_reference_s / result.sdf_build_s:.0f}x faster", "")
        st.add_row("query_points_per_s (value + gradient, 1M pts)",
                   f"{result.query_points_per_s / 1e6:.1f} M/s",
                   f"{result.query_reference_points_per_s / 1e6:.1f} M/s (scipy)",
                   f"{result.query_points_per_s / result.query_reference_points_per_s:.1f}x",
                   ">= 10 M/s")
        st.add_row(f"oracle_70k_11_poses_s ({result.oracle_points:,} pts)",
                   f"{1e3 * result.oracle_70k_11_poses_s:.1f} ms",
                   f"{1e3 * result.oracle_reference_11_poses_s:.1f} ms (numpy)",
                   f"{result.oracle_reference_11_poses_s / result.oracle_70k_11_poses_s:.1f}x",
                   "<= 50 ms")
        st.add_row("oracle_70k_sd_s (11 poses x 13)", f"{1e3 * result.oracle_70k_sd_s:.1f} ms",
                   "", "", "")
        console.print(st)
    if open_rows is not None:
        ot = Table(title="Open scans: SDF error against the closed mesh's exact SDF, probes "
                         "from 10 mm inside to 20 mm above the kept surface")
        for col in ("case", "mode", "open edges", "build s", "max / rms mm", "max above mm",
                    "sign agree", "refused"):
            ot.add_column(col, justify="left" if col in ("case", "mode", "refused") else "right")
        for r in open_rows:
            done = not r.refused
            ot.add_row(r.case, r.mode, f"{r.open_edges:,}", f"{r.build_s:.2f}",
                       f"{r.max_err_mm:.3f} / {r.rms_err_mm:.3f}" if done else "",
                       f"{r.max_err_above_mm:.3f}" if done else "",
                       f"{r.sign_agreement:.3f}" if done else "", r.refused[:60])
        console.print(ot)
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(gb.as_json(result, rows, open_rows), indent=2))
        console.print(f"wrote {json_path}")


def _env_ids(ids: str | None) -> list[str]:
    known = registered_env_ids()
    if ids is None:
        return known
    chosen = [i.strip() for i in ids.split(",") if i.strip()]
    bad = [i for i in chosen if i not in known]
    if bad:
        fail(f"unknown env ids {bad}; registered: {', '.join(known)}")
    return chosen


@bench_app.command("envs")
def bench_envs(
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the figures here.")]
    = None,
    steps: Annotated[int, typer.Option(min=10, help="Env steps per id.")] = 2000,
    ids: Annotated[str | None, typer.Option(
        help="Comma-separated env ids (default: every contactbench id).")] = None,
    reference: Annotated[bool, typer.Option(
        help="Also time PandaPush-v3 when panda-gym is installed.")] = True,
    rounds: Annotated[int, typer.Option(
        min=1, help="Chunks the ids take turns in (a load change hits all alike).")] = 4,
) -> None:
    """Env steps per second, one core, all features on, beside PandaPush-v3."""
    from rich.progress import Progress

    from contactbench import bench as eb
    from contactbench.geometry.benchmark import machine_info

    chosen = _env_ids(ids)
    total = steps * (len(chosen) + int(reference))
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("envs", total=total)

        def step(env_id: str, i: int) -> None:
            progress.update(task, advance=1, description=env_id)

        if steps < rounds:
            fail(f"--steps ({steps}) must be at least --rounds ({rounds})")
        result = eb.throughput(chosen, steps=steps, reference=reference, rounds=rounds,
                               progress=step)
    ref = result["reference"].get(eb.REFERENCE_ID, {}).get("steps_per_s")
    table = Table(title=f"Env throughput, one core, {steps} steps each in {rounds} turns, "
                        "random actions")
    for col in ("env", "steps/s", "steps/s incl. resets", "reset s", f"vs {eb.REFERENCE_ID}"):
        table.add_column(col, justify="left" if col == "env" else "right")
    rows = list(result["envs"].items()) + list(result["reference"].items())
    for env_id, r in rows:
        ratio = f"{r['steps_per_s'] / ref:.2f}x" if ref else ""
        table.add_row(env_id, f"{r['steps_per_s']:.0f}", f"{r['steps_per_s_with_resets']:.0f}",
                      f"{r['reset_s']:.3f}", ratio)
    console.print(table)
    if "reference_missing" in result:
        console.print(f"[yellow]{result['reference_missing']}[/yellow]")
    if json_path is not None:
        result["machine"] = machine_info()
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(result, indent=2))
        console.print(f"wrote {json_path}")


@bench_app.command("nominal")
def bench_nominal(
    env_id: Annotated[str, typer.Option("--env", help="Env id.")] = "contactbench/Insert-v0",
    seeds: Annotated[int, typer.Option(min=1, help="Episodes per perturbation level.")] = 100,
    perturbations: Annotated[str, typer.Option(
        help="Comma-separated levels from none, narrow, wide.")] = "none,narrow,wide",
    split: Annotated[str, typer.Option(help="train or test contexts.")] = "train",
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the rows here.")]
    = None,
) -> None:
    """Open-loop execution of the nominal trajectory: success per perturbation level."""
    from rich.progress import Progress

    from contactbench import bench as eb
    from contactbench.envs.context import PERTURBATIONS, SPLITS

    _env_ids(env_id)
    levels = [p.strip() for p in perturbations.split(",") if p.strip()]
    bad = [p for p in levels if p not in PERTURBATIONS]
    if bad or split not in SPLITS:
        fail(f"perturbations must come from {PERTURBATIONS} and split from {SPLITS}; got "
              f"{perturbations!r}, {split!r}")
    rows = []
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task(env_id, total=seeds * len(levels))
        for level in levels:
            progress.update(task, description=f"{env_id} {level}")
            rows.extend(eb.open_loop(env_id, range(seeds), level, split,
                                     progress=lambda: progress.update(task, advance=1)))
    table = Table(title=f"Open-loop nominal, {env_id}, {split} contexts, seeds 0-{seeds - 1}")
    for col in ("perturbation", "variant", "success", "rate", "invalid (guard)"):
        table.add_column(col, justify="left" if col in ("perturbation", "variant") else "right")
    for i, r in enumerate(rows):
        last_of_level = i + 1 == len(rows) or rows[i + 1].variant is None
        table.add_row(r.perturbation, r.variant or "all", f"{r.successes}/{r.seeds - r.invalid}",
                      f"{100 * r.success_rate:.0f}%" if r.seeds > r.invalid else "-",
                      str(r.invalid), end_section=last_of_level)
    console.print(table)
    if json_path is not None:
        from contactbench.geometry.benchmark import machine_info

        data = {"rows": [{**r.__dict__, "success_rate": r.success_rate} for r in rows],
                "machine": machine_info()}
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(data, indent=2))
        console.print(f"wrote {json_path}")


@bench_app.command("stocs-suite")
def bench_stocs_suite(
    json_path: Annotated[Path | None, typer.Option(
        "--json", help="Write {tasks, success_rate, time_median_s, failures} here.")] = None,
    n: Annotated[int, typer.Option("--n", min=1, help="Tasks to draw.")] = 36,
    seed: Annotated[int, typer.Option(min=0, help="Seed the tasks are drawn from.")] = 0,
    time_limit: Annotated[float, typer.Option(
        "--time-limit", min=1.0, help="Planner seconds per task.")] = 60.0,
    kinds: Annotated[str, typer.Option(
        help="Comma-separated task kinds to alternate, from push, pivot.")] = "push,pivot",
) -> None:
    """STOCS on pushes and pivots of pybullet_data meshes it was not tuned on.

    Each task rests a drawn mesh (random_urdfs blobs, duck, teddy, bunny, ...)
    on a plane at a drawn scale and friction and plans it with the thesis'
    default settings. --json is rewritten after every task; exit status 130
    on Ctrl-C (the tasks done so far are kept), 2 on bad input.
    """
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from contactbench.reproduce.stocs import suite

    try:
        tasks = suite.suite_tasks(n, seed, kinds)
    except ValueError as exc:
        fail(str(exc))
    rows: list[dict] = []
    cols = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TimeElapsedColumn())
    interrupted = False
    with Progress(*cols, console=console, transient=True) as progress:
        bar = progress.add_task("STOCS suite", total=len(tasks))

        def step(task, row) -> None:
            if row is None:
                progress.update(bar, description=task.name)
                return
            rows.append(row)
            progress.advance(bar)
            _write_json(json_path, {"tasks": rows, **suite.summarise(rows)}, quiet=True)

        try:
            suite.run_suite(tasks, time_limit, progress=step)
        except KeyboardInterrupt:
            interrupted = True
    payload = {"tasks": rows, **suite.summarise(rows)}
    table = Table(title=f"STOCS generalisation suite, seed {seed}, {len(rows)}/{len(tasks)} "
                        f"tasks, {time_limit:g} s limit")
    for col in ("#", "mesh", "scale cm", "mu", "kind", "status", "time s", "iters", "cause"):
        table.add_column(col, justify="right" if col in ("#", "scale cm", "mu", "time s",
                                                         "iters") else "left",
                         no_wrap=col != "cause")
    for i, r in enumerate(rows):
        status = f"[green]{r['status']}[/green]" if r["status"] == "SUCCESS" else \
            f"[red]{r['status']}[/red]"
        # random_urdfs/511/511.obj -> random_urdfs/511: the name says the rest.
        mesh = r["mesh"].removeprefix(suite.PYBULLET_DATA).removesuffix(".obj")
        head, _, tail = mesh.rpartition("/")
        table.add_row(str(i), escape(head if head.endswith("/" + tail) else mesh),
                      f"{100 * r['extent_m']:.1f}", f"{r['mu_env']:.2f}", r["kind"], status,
                      "-" if r["time_s"] is None else f"{r['time_s']:.1f}",
                      "-" if r["outer_iters"] is None else str(r["outer_iters"]),
                      escape(r["failure"] or ""))
    console.print(table)
    ok = sum(r["status"] == "SUCCESS" for r in rows)
    console.print(f"success {ok}/{len(rows)} ({100 * payload['success_rate']:.0f}%), median "
                  f"planner time {payload['time_median_s']:.1f} s")
    for kind in suite.parse_kinds(kinds):
        mine = [r for r in rows if r["kind"] == kind]
        if mine:
            console.print(f"  {kind}: {sum(r['status'] == 'SUCCESS' for r in mine)}/{len(mine)}")
    if payload["failures"]:
        console.print("failures: " + ", ".join(f"{escape(k)} {v}"
                                               for k, v in payload["failures"].items()))
    _write_json(json_path, payload)
    if interrupted:
        console.print("interrupted: the rows of the tasks done so far were kept")
        raise typer.Exit(EXIT_INTERRUPTED)


# -- eval ----------------------------------------------------------------------------------


@app.command("eval")
def eval_cmd(
    env_id: Annotated[str, typer.Option("--env", help="Env id, e.g. contactbench/Insert-v0.")],
    policy: Annotated[str, typer.Option(
        help="'open-loop' or a policy-package directory (e.g. from `contactbench train`).")]
    = "open-loop",
    split: Annotated[str, typer.Option(help="train (in-distribution) or test (OOD).")]
    = "train",
    perturbation: Annotated[str, typer.Option(help="none, narrow or wide (Table 7.5).")]
    = "narrow",
    episodes: Annotated[int, typer.Option(min=1, help="Episodes to run.")] = 20,
    seed: Annotated[int, typer.Option(min=0, help="Seed the episode seeds derive from.")] = 0,
    out: Annotated[Path | None, typer.Option(help="Write the results JSON here.")] = None,
) -> None:
    """Score a policy on an env and print the scorecard (results JSON with --out)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from contactbench.envs.context import PERTURBATIONS, SPLITS
    from contactbench.evaluation import episode_seeds, evaluate
    from contactbench.policies import load_policy
    from contactbench.scorecard import scorecard

    _env_ids(env_id)
    if split not in SPLITS:
        fail(f"--split must be one of {SPLITS}; got {split!r}")
    if perturbation not in PERTURBATIONS:
        fail(f"--perturbation must be one of {PERTURBATIONS}; got {perturbation!r}")
    try:
        pol = load_policy(policy)
    except ValueError as exc:
        fail(str(exc))
    seeds = episode_seeds(seed, episodes)
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[ok]} ok"), console=console, transient=True) as bar:
        task = bar.add_task(f"eval {env_id}", total=episodes, ok=0)
        ok = 0

        def step(r) -> None:
            nonlocal ok
            ok += int(r.success)
            bar.update(task, advance=1, ok=ok)

        doc = evaluate(env_id, pol, split=split, perturbation=perturbation, seeds=seeds,
                       seed=seed, progress=step)
    console.print(scorecard(doc))
    _write_json(out, doc)


@app.command("train")
def train_cmd(
    env_id: Annotated[str, typer.Option("--env", help="Env id, e.g. contactbench/Insert-v0.")],
    method: Annotated[str, typer.Option(
        help="rl, rrl, pcip, pcip-np, pcip-nc or pcip-nw (thesis Table 7.3).")],
    budget: Annotated[str, typer.Option(help="cpu-small or full (or smoke, for tests).")]
    = "cpu-small",
    seed: Annotated[int, typer.Option(min=0, help="Training seed.")] = 0,
    out: Annotated[Path | None, typer.Option(
        help="Run directory (default runs/<env>/<method>-<budget>-s<seed>); rerun to resume.")]
    = None,
    perturbation: Annotated[str, typer.Option(help="Training perturbation (Table 7.5).")]
    = "narrow",
    env_kwargs: Annotated[str | None, typer.Option(
        help='Extra env keyword arguments as JSON, e.g. \'{"action_scale": [0.01, 0.01, 0.01, '
             '0.1, 0.1, 0.1]}\'; recorded in config.json, and eval uses them.')] = None,
) -> None:
    """Train a baseline with PPO; writes checkpoints, config.json, curve.csv and curve.png."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from contactbench.datasets.cli import parse_env_kwargs

    with requires_extra("train"):
        from contactbench.policies.config import make_config
        from contactbench.policies.runner import Trainer

    _env_ids(env_id)
    try:
        cfg = make_config(env_id, method, budget, seed, perturbation=perturbation,
                          env_kwargs=parse_env_kwargs(env_kwargs))
    except ValueError as exc:
        fail(str(exc))
    out = out or Path("runs") / env_id.split("/")[-1] / f"{method}-{budget}-s{seed}"
    try:
        trainer = Trainer(cfg, out)
    except ValueError as exc:
        fail(str(exc))
    done = trainer.done_iterations
    if done:
        console.print(f"resuming {out} from iteration {done}")
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[stats]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                  console=console) as bar:
        task = bar.add_task(f"{method} {env_id}", total=cfg.budget.iterations,
                            completed=done, stats="")

        def step(row) -> None:
            rate = row["success_rate"]
            bar.update(task, completed=row["iteration"], stats=(
                f"success {'-' if rate is None else f'{100 * rate:.0f}%'}  "
                f"reward {row['mean_reward']:.2f}"))

        trainer.progress = step
        row = trainer.run()
    console.print(f"trained {row.get('env_steps', 0)} env steps in {row.get('wall_s', 0):.0f} s; "
                  f"wrote {out}/ (policy.json, config.json, curve.csv, curve.png)")


# -- reproduce: thesis tables ----------------------------------------------------------------

reproduce_app = typer.Typer(help="Re-run the thesis' tables beside the thesis' numbers.",
                            no_args_is_help=True)
app.add_typer(reproduce_app, name="reproduce")

_TasksFile = Annotated[Path | None, typer.Option(
    "--tasks-file", help="Tasks YAML (default: the shipped STOCS tasks).")]
_TaskNames = Annotated[str | None, typer.Option(
    "--tasks", help="Comma-separated task names, 4.1 / 4.2 for a table, or user for the tasks "
                    "of no table (default: all).")]
_TimeLimit = Annotated[float, typer.Option("--time-limit", min=1.0,
                                           help="Planner seconds per task.")]
_AssetsDir = Annotated[Path | None, typer.Option(
    "--assets-dir", envvar="CONTACTBENCH_ASSETS_DIR",
    help="STOCS-3D meshes folder; without it the procedural stand-ins are used.")]
_JsonOut = Annotated[Path | None, typer.Option("--json", help="Write the rows here.")]
_PlotDir = Annotated[Path | None, typer.Option("--plot", help="Write PNG figures here.")]


def _stocs_tasks(tasks_file: Path | None, names: str | None, assets_dir: Path | None):
    """Load and select the tasks; bad input ends the command with exit code 2."""
    from contactbench.reproduce import stocs

    try:
        if assets_dir is not None and not assets_dir.is_dir():
            raise ValueError(f"--assets-dir {str(assets_dir)!r} is not a directory; pass the "
                             "STOCS-3D meshes folder or leave it out for the stand-ins")
        return stocs.select_tasks(stocs.load_tasks(tasks_file), names)
    except ValueError as exc:
        fail(str(exc))


# Exit codes of the reproduce stocs commands (documented in their help and README.md).
EXIT_TASK_FAILED = 3  # the batch ran, but a task could not be built or planned
EXIT_INTERRUPTED = 130  # Ctrl-C: the rows done so far were written


def _run_with_progress(tasks, oracles: list[str], time_limit: float, assets_dir: Path | None,
                       plot: Path | None, robustness: int = 0,
                       save=None) -> tuple[list[dict], bool]:
    """Every task x oracle (x copy) under one progress bar: (rows, interrupted).

    One row per task and oracle, in that order, whatever happens: on Ctrl-C
    the tasks not finished get ``INTERRUPTED`` rows. ``save(rows)`` is called
    after each finished task, so a ``--json`` file is always current.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from contactbench.reproduce import stocs

    done: dict[tuple[str, str], dict] = {}
    copies = 1 + robustness

    def ordered(final: bool) -> list[dict]:
        out = []
        for o in oracles:
            for t in tasks:
                row = done.get((o, t.name))
                if row is None and final:
                    row = stocs.failed_row(t, o, stocs.INTERRUPTED,
                                           "interrupted (Ctrl-C) before this task finished")
                if row is not None:
                    out.append(row)
        return out

    cols = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TimeElapsedColumn())
    interrupted = False
    with Progress(*cols, console=console, transient=True) as progress:
        bar = progress.add_task("STOCS", total=len(tasks) * len(oracles) * copies)
        try:
            for oracle in oracles:
                solves: dict[str, int] = {}

                def step(task, row, oracle=oracle, solves=solves) -> None:
                    if row is None:
                        progress.update(bar, description=f"{task.name} ({oracle})")
                        return
                    # A task that could not be built had no solves: its copies count as done.
                    progress.advance(bar, copies - solves.pop(task.name, 0))
                    done[(oracle, task.name)] = row
                    if save is not None:
                        save(ordered(final=False))

                def on_solve(task, copy, oracle=oracle, solves=solves) -> None:
                    solves[task.name] = solves.get(task.name, 0) + 1
                    progress.advance(bar)
                    if copy < robustness:
                        progress.update(bar, description=f"{task.name} ({oracle}) copy "
                                        f"{copy + 1}/{robustness}")

                stocs.run_tasks(tasks, oracle=oracle, time_limit=time_limit,
                                assets_dir=assets_dir, progress=step, plot_dir=plot,
                                robustness=robustness, on_solve=on_solve)
        except KeyboardInterrupt:
            interrupted = True
        except ValueError as exc:  # bad arguments, refused before any task ran
            progress.stop()
            fail(str(exc))
    return ordered(final=True), interrupted


def _write_json(path: Path | None, payload, quiet: bool = False) -> None:
    """Write ``payload`` to ``path`` (if given) whole: a reader never sees half a file."""
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(json.dumps(payload, indent=2))
        tmp.replace(path)
        if not quiet:
            console.print(f"wrote {path}")


def _print_failures(rows: list[dict]) -> None:
    from rich.markup import escape

    from contactbench.reproduce import stocs

    for note in stocs.failure_notes(rows):
        console.print(f"[red]not planned:[/red] {escape(note)}", highlight=False)


def _stocs_exit(rows: list[dict], interrupted: bool) -> None:
    """Exit 130 if interrupted, 3 if a task gave no plan (GEOMETRY_ERROR / ERROR), else 0."""
    from contactbench.reproduce import stocs

    if interrupted:
        console.print("interrupted: the rows of the tasks done so far were kept")
        raise typer.Exit(EXIT_INTERRUPTED)
    if any(r["status"] in (stocs.GEOMETRY_ERROR, stocs.ERROR) for r in rows):
        raise typer.Exit(EXIT_TASK_FAILED)


@reproduce_app.command("stocs")
def reproduce_stocs(
    tasks_file: _TasksFile = None,
    tasks: _TaskNames = None,
    oracle: Annotated[str, typer.Option(
        help="mvo, tamvo, tamvo+sd, tamvo+ts or tamvo+sd+ts (thesis default).")]
    = "tamvo+sd+ts",
    time_limit: _TimeLimit = 600.0,
    assets_dir: _AssetsDir = None,
    json_path: _JsonOut = None,
    plot: _PlotDir = None,
    mu_strategy: Annotated[str | None, typer.Option(
        help="IPOPT's barrier update for every task, adaptive or monotone (default: each "
             "task's own).")] = None,
    proximal_weight: Annotated[float | None, typer.Option(
        min=0.0, help="Proximal-term weight for every task (default: each task's own).")]
    = None,
    robustness: Annotated[int, typer.Option(
        min=0, help="Also solve K perturbed copies of each task (positions moved 1e-9 m, "
                    "cloud reordered, another MUMPS ordering) and report the fraction "
                    "solved.")] = 0,
) -> None:
    """Thesis Tables 4.1 / 4.2: STOCS on every task, beside the thesis' figures.

    User tasks (no table in the tasks file) are shown in a table of their own.
    Exit status: 0 when every task was planned (whatever the planner's
    status); 3 when the batch ran but a task could not be built
    (GEOMETRY_ERROR) or raised (ERROR); 2 on bad input, before any work; 130
    on Ctrl-C. --json is written in every case, one row per task.
    """
    import dataclasses

    from contactbench.planners.sip import OracleConfig
    from contactbench.planners.stocs import MU_STRATEGIES
    from contactbench.reproduce import stocs

    selected = _stocs_tasks(tasks_file, tasks, assets_dir)
    try:
        OracleConfig.named(oracle)
    except ValueError as exc:
        fail(str(exc))
    if mu_strategy is not None and mu_strategy not in MU_STRATEGIES:
        fail(f"--mu-strategy must be one of {', '.join(MU_STRATEGIES)}; got {mu_strategy!r}")
    # One setting across the tasks, e.g. to measure it everywhere (BENCHMARKS.md).
    overrides = {k: v for k, v in (("mu_strategy", mu_strategy),
                                   ("proximal_weight", proximal_weight)) if v is not None}
    selected = [dataclasses.replace(t, **overrides) for t in selected]
    rows, interrupted = _run_with_progress(
        selected, [oracle], time_limit, assets_dir, plot, robustness,
        save=lambda done: _write_json(json_path, done, quiet=True))
    for table in stocs.results_tables(
            rows, f"STOCS ({oracle}), thesis Tables 4.1 / 4.2: ours (thesis)",
            f"STOCS ({oracle}), user tasks"):
        console.print(table)
    _print_failures(rows)
    _write_json(json_path, rows)
    if plot is not None:
        console.print(f"wrote {sum(r['plot'] is not None for r in rows)} figures to {plot}")
    _stocs_exit(rows, interrupted)


@reproduce_app.command("stocs-oracles")
def reproduce_stocs_oracles(
    tasks_file: _TasksFile = None,
    tasks: _TaskNames = None,
    time_limit: _TimeLimit = 600.0,
    assets_dir: _AssetsDir = None,
    json_path: _JsonOut = None,
    plot: _PlotDir = None,
) -> None:
    """Thesis Figs. 4.7 / 4.8: success and index points of the five oracles.

    Exit status as for ``reproduce stocs``: 0, 3 (a task could not be built
    or raised), 2 (bad input) or 130 (Ctrl-C); --json is written in every case.
    """
    from contactbench.reproduce import stocs

    def payload(rows: list[dict]) -> dict:
        return {"summary": stocs.summarise_oracles(rows), "rows": rows}

    selected = _stocs_tasks(tasks_file, tasks, assets_dir)
    rows, interrupted = _run_with_progress(
        selected, list(stocs.ORACLES), time_limit, assets_dir, None,
        save=lambda done: _write_json(json_path, payload(done), quiet=True))
    summary = stocs.summarise_oracles(rows)
    console.print(stocs.oracle_matrix_table(rows))
    console.print(stocs.oracle_summary_table(summary))
    _print_failures(rows)
    _write_json(json_path, payload(rows))
    if plot is not None:
        from contactbench.reproduce.stocs.plot import plot_oracles

        console.print(f"wrote {plot_oracles(summary, plot / 'stocs_oracles.png')}")
    _stocs_exit(rows, interrupted)


@reproduce_app.command("pcip")
def reproduce_pcip(
    budget: Annotated[str, typer.Option(help="cpu-small or full (smoke: a quick check).")]
    = "cpu-small",
    out: Annotated[Path, typer.Option(help="Runs, evaluations, JSON and figures go here.")]
    = Path("reproduce-pcip"),
    envs: Annotated[str | None, typer.Option(
        help="Comma-separated env ids (default: Insert-v0 and Pivot-v0).")] = None,
    methods: Annotated[str | None, typer.Option(
        help="Comma-separated methods (default: open-loop and all six learned).")] = None,
    seeds: Annotated[str, typer.Option(help="Comma-separated training seeds.")] = "0,1,2",
    episodes: Annotated[int | None, typer.Option(
        min=1, help="Episodes per condition (default: 30 cpu-small, 100 full).")] = None,
    reps: Annotated[int, typer.Option(min=100, help="Bootstrap resamples (rliable).")] = 50_000,
) -> None:
    """Figs. 7.7 / 7.8: train, evaluate ID/OOD x none/narrow/wide, IQM with 95% CIs."""
    with requires_extra("train"):
        from contactbench.reproduce import pcip

    try:
        seed_list = [int(s) for s in seeds.split(",") if s.strip()]
    except ValueError:
        fail(f"--seeds must be comma-separated integers; got {seeds!r}")
    env_list = [e.strip() for e in envs.split(",")] if envs else list(pcip.ENVS)
    method_list = [m.strip() for m in methods.split(",")] if methods else list(pcip.ALL_METHODS)
    with console.status("reproduce pcip") as status:
        try:
            rows = pcip.run(budget, out, envs=env_list, methods=method_list, seeds=seed_list,
                            episodes=episodes, progress=lambda msg: status.update(msg))
        except ValueError as exc:
            fail(str(exc))
    agg = pcip.aggregate(rows, reps=reps)
    conds = [pcip.condition_label(s, p) for _, s, p in pcip.CONDITIONS]
    for env, per_method in agg.items():
        table = Table(title=f"Figs. 7.7 / 7.8, {env}, budget {budget}: success IQM "
                            "[95% stratified-bootstrap CI] over training seeds")
        table.add_column("method")
        for c in conds:
            table.add_column(c, justify="right")
        for m, cells in per_method.items():
            table.add_row(m, *[f"{100 * cells[c]['iqm']:.0f}% [{100 * cells[c]['lo']:.0f}, "
                               f"{100 * cells[c]['hi']:.0f}]" if c in cells else "" for c in conds])
        console.print(table)
    checks = Table(title="The thesis' findings (it gives the figures as bar charts only)")
    for col in ("env", "thesis says", "here"):
        checks.add_column(col)
    for f in pcip.findings(agg):
        holds = {True: "[green]holds[/green]", False: "[red]does not hold[/red]",
                 None: "not run"}[f["holds"]]
        checks.add_row(f["env"], f["claim"], holds)
    console.print(checks)
    paths = pcip.plot(agg, out)
    _write_json(out / "pcip.json", {"budget": budget, "rows": rows, "aggregate": agg,
                                    "findings": pcip.findings(agg)})
    for p in paths:
        console.print(f"wrote {p}")


if __name__ == "__main__":
    app()
