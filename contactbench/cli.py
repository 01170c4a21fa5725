"""The ``contactbench`` command."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from contactbench import __version__
from contactbench.bench_cli import (  # noqa: F401  (re-exported)
    bench_app,
    bench_stocs_suite,
    check_env_ids,
    registered_env_ids,
)
from contactbench.console import (
    EXIT_INTERRUPTED,
    EXIT_TASK_FAILED,
    fail,
    make_console,
    requires_extra,
    write_json,
)

app = typer.Typer(help="contactbench: contact-rich manipulation benchmark.",
                  no_args_is_help=True, add_completion=False)


def _register_subapps() -> None:
    from contactbench.datasets.cli import dataset_app
    from contactbench.leaderboard.cli import leaderboard_app

    app.add_typer(bench_app, name="bench")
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
    env_kwargs: Annotated[str | None, typer.Option(
        help='Extra env keyword arguments as JSON, e.g. \'{"objects": ["peg"]}\' (a '
             "leaderboard protocol's, as its page prints them).")] = None,
    workers: Annotated[int, typer.Option(
        min=1, help="Episodes run in parallel, one env per worker (same results).")] = 1,
    executor: Annotated[str, typer.Option(help="local (process pool) or ray.")] = "local",
    ray_address: Annotated[str | None, typer.Option(
        help="With --executor ray: an existing cluster (e.g. ray://host:10001, auto).")] = None,
) -> None:
    """Score a policy on an env and print the scorecard (results JSON with --out)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from contactbench.datasets.cli import parse_env_kwargs
    from contactbench.envs.context import PERTURBATIONS, SPLITS
    from contactbench.evaluation import episode_seeds, evaluate, make_env
    from contactbench.executor import check_executor
    from contactbench.policies import load_policy
    from contactbench.scorecard import scorecard

    check_env_ids(env_id)
    try:
        check_executor(executor, workers, ray_address)
    except ValueError as exc:
        fail(str(exc))
    if split not in SPLITS:
        fail(f"--split must be one of {SPLITS}; got {split!r}")
    if perturbation not in PERTURBATIONS:
        fail(f"--perturbation must be one of {PERTURBATIONS}; got {perturbation!r}")
    try:
        kwargs = parse_env_kwargs(env_kwargs)
        pol = load_policy(policy)
    except ValueError as exc:
        fail(str(exc))
    try:
        # Made once up front so a bad argument is reported before any episode runs.
        make_env(env_id, pol, split, perturbation, kwargs).close()
    except (ValueError, TypeError) as exc:
        fail(f"the env could not be made with --env-kwargs {env_kwargs!r}: {exc}")
    seeds = episode_seeds(seed, episodes)
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[ok]} ok"), console=console, transient=True) as bar:
        task = bar.add_task(f"eval {env_id}", total=episodes, ok=0)
        ok = 0

        def step(r) -> None:
            nonlocal ok
            ok += int(r.success)
            bar.update(task, advance=1, ok=ok)

        try:
            doc = evaluate(env_id, pol, split=split, perturbation=perturbation, seeds=seeds,
                           env_kwargs=kwargs, seed=seed, progress=step, workers=workers,
                           executor=executor, ray_address=ray_address)
        except ValueError as exc:  # an executor that cannot run, a policy that cannot travel
            fail(str(exc))
    console.print(scorecard(doc))
    write_json(console, out, doc)


@app.command("train")
def train_cmd(
    env_id: Annotated[str, typer.Option("--env", help="Env id, e.g. contactbench/Insert-v0.")],
    method: Annotated[str, typer.Option(
        help="rl, rrl, pcip, pcip-np, pcip-nc or pcip-nw (thesis Table 7.3).")],
    budget: Annotated[str, typer.Option(
        help="cpu-small, cpu-medium or full (or smoke, for tests).")] = "cpu-small",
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
        from contactbench.policies.runner import Trainer, env_factory

    check_env_ids(env_id)
    try:
        cfg = make_config(env_id, method, budget, seed, perturbation=perturbation,
                          env_kwargs=parse_env_kwargs(env_kwargs))
    except ValueError as exc:
        fail(str(exc))
    try:
        # Made once up front so a bad value is reported before the workers start.
        env_factory(cfg)().close()
    except (ValueError, TypeError) as exc:
        fail(f"the env could not be made with --env-kwargs {env_kwargs!r}: {exc}")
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
        save=lambda done: write_json(console, json_path, done, quiet=True))
    for table in stocs.results_tables(
            rows, f"STOCS ({oracle}), thesis Tables 4.1 / 4.2: ours (thesis)",
            f"STOCS ({oracle}), user tasks"):
        console.print(table)
    _print_failures(rows)
    write_json(console, json_path, rows)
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
        save=lambda done: write_json(console, json_path, payload(done), quiet=True))
    summary = stocs.summarise_oracles(rows)
    console.print(stocs.oracle_matrix_table(rows))
    console.print(stocs.oracle_summary_table(summary))
    _print_failures(rows)
    write_json(console, json_path, payload(rows))
    if plot is not None:
        from contactbench.reproduce.stocs.plot import plot_oracles

        console.print(f"wrote {plot_oracles(summary, plot / 'stocs_oracles.png')}")
    _stocs_exit(rows, interrupted)


@reproduce_app.command("ipcc")
def reproduce_ipcc(
    cases: Annotated[str, typer.Option(
        help="Comma-separated: glass, bowl, humanoid (Table 3.1), sweep (Table 3.2).")]
    = "glass,bowl,humanoid,sweep",
    oracles: Annotated[str, typer.Option(help="Comma-separated: lso, mvo.")] = "lso,mvo",
    distances: Annotated[str, typer.Option(
        help="Palm-to-centre distances of the sweep, m, comma-separated.")]
    = "0.06,0.08,0.10,0.12",
    angle_step: Annotated[float, typer.Option(help="Angle step of the sweep, degrees.")] = 15.0,
    time_limit: _TimeLimit = 120.0,
    json_path: _JsonOut = None,
    plot: _PlotDir = None,
) -> None:
    """Thesis Tables 3.1 and 3.2 / Fig. 3.4: IPCC on the glass, bowl, humanoid and sphere sweep.

    With --json, the file is rewritten after every start, and a run started
    again on the same file runs only the starts it lacks (same settings
    only: another run's file is refused, never overwritten); what the file
    holds of cases not run now is kept.
    """
    from contactbench.reproduce.ipcc.command import run

    run(console, cases=cases, oracles=oracles, distances=distances, angle_step=angle_step,
        time_limit=time_limit, json_path=json_path, plot=plot)


@reproduce_app.command("pcip")
def reproduce_pcip(
    budget: Annotated[str, typer.Option(
        help="cpu-small, cpu-medium or full (smoke: a quick check).")] = "cpu-small",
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
    workers: Annotated[int, typer.Option(
        min=1, help="Processes evaluating each cell's episodes (same results).")] = 1,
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
                            episodes=episodes, progress=lambda msg: status.update(msg),
                            workers=workers)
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
    curves = pcip.learning_curves(out, budget, envs=env_list, methods=method_list,
                                  seeds=seed_list)
    paths = pcip.plot(agg, out) + pcip.plot_curves(curves, out)
    write_json(console, out / "pcip.json", {"budget": budget, "rows": rows, "aggregate": agg,
                                    "findings": pcip.findings(agg), "curves": curves})
    for p in paths:
        console.print(f"wrote {p}")


if __name__ == "__main__":
    app()
