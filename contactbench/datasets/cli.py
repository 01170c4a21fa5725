"""``contactbench dataset ...``: generate, info, verify, export-minari (a Typer app).

Registered in :mod:`contactbench.cli` as ``app.add_typer(dataset_app, name="dataset")``;
``python -m contactbench.datasets`` runs it alone. Bad input exits 2 with one
line; ``verify`` exits 1 when the dataset has problems, listing them, and
every other command exits 1 with one line naming the damaged file and the
``verify`` command to run when it meets a damaged dataset
(:class:`~contactbench.datasets.errors.DatasetCorrupt`). ``info`` hashes
every file first, so it never summarises a dataset whose data changed.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer
from rich.console import Console
from rich.table import Table

from contactbench.console import fail, make_console
from contactbench.datasets.errors import DatasetCorrupt, DatasetError
from contactbench.typed import load_value

dataset_app = typer.Typer(help="Nominal banks and rollout datasets (LeRobot v3.0 layout).",
                          no_args_is_help=True, add_completion=False)
console = make_console(120)


def fail_dataset(exc: ValueError) -> NoReturn:
    """One line on stderr: exit 1 for a damaged dataset, 2 for bad input."""
    fail(str(exc), code=1 if isinstance(exc, DatasetCorrupt) else 2)


def parse_env_kwargs(text: str | None) -> dict:
    """``--env-kwargs`` JSON -> a dict ({} for None); ValueError says what to pass."""
    if not text:
        return {}
    try:
        kwargs = json.loads(text)
    except ValueError as exc:
        raise ValueError(f"--env-kwargs must be a JSON object: {exc}") from None
    # The values are the env's to check; the shape (an object with string keys) is ours.
    return load_value(Mapping[str, Any], kwargs,
                      where="--env-kwargs (a JSON object, e.g. '{\"objects\": [\"peg\"]}')")


@dataset_app.command()
def generate(
    env_id: Annotated[str, typer.Option("--env", help="Env id, e.g. contactbench/Pivot-v0.")],
    out: Annotated[Path, typer.Option(help="Dataset folder (an unfinished one is resumed).")],
    split: Annotated[str, typer.Option(help="train or test (Table 7.4).")] = "train",
    perturbation: Annotated[str, typer.Option(help="none, narrow or wide (Table 7.5).")]
    = "narrow",
    episodes: Annotated[int, typer.Option(help="Episodes N.")] = 10,
    seed: Annotated[int, typer.Option(help="Episode seeds are episode_seeds(seed, N).")] = 0,
    workers: Annotated[int, typer.Option(help="Parallel workers.")] = 1,
    executor: Annotated[str, typer.Option(help="local (process pool) or ray.")] = "local",
    ray_address: Annotated[str | None, typer.Option(
        help="With --executor ray: an existing cluster (e.g. ray://host:10001, auto).")] = None,
    policy: Annotated[str | None, typer.Option(
        help="Record rollouts of 'open-loop' or a policy-package DIR; without it, a nominal "
             "bank.")] = None,
    env_kwargs: Annotated[str | None, typer.Option(
        help='Extra env keyword arguments as JSON, e.g. \'{"objects": ["peg"]}\'.')] = None,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
) -> None:
    """Generate a nominal bank (or, with --policy, rollouts): parallel, resumable, deterministic."""
    from contactbench.datasets.generate import GenerateSpec
    from contactbench.datasets.generate import generate as run

    try:
        kwargs = parse_env_kwargs(env_kwargs)
    except ValueError as exc:
        fail(str(exc))
    if policy is not None:
        from contactbench.policies import load_policy

        try:
            load_policy(policy)
        except ValueError as exc:
            fail(str(exc))
    try:
        spec = GenerateSpec(env_id=env_id, split=split, perturbation=perturbation,
                            episodes=episodes, seed=seed, policy=policy, env_kwargs=kwargs)
        res = run(spec, out, workers=workers, executor=executor, ray_address=ray_address,
                  progress=not quiet)
    except ValueError as exc:  # DatasetError included
        fail_dataset(exc)
    c = res.manifest["counts"]
    verb = "already complete" if res.generated == 0 and res.skipped == spec.episodes else (
        f"generated {res.generated}" + (f", resumed past {res.skipped}" if res.skipped else "")
        + (f", {res.repaired} damaged shard(s) generated again" if res.repaired else ""))
    console.print(f"{res.root}: {c['episodes']} episodes, {c['frames']} frames, planner "
                  f"SUCCESS {c['planner_success']}/{c['episodes']} ({verb}; "
                  f"{res.wall_s:.1f} s)", highlight=False)


@dataset_app.command()
def info(
    path: Annotated[Path, typer.Argument(help="Dataset folder.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead.")] = False,
    episodes: Annotated[int, typer.Option(help="Episode rows to list.")] = 20,
) -> None:
    """Print the episodes, frames, features and planner success rate of a dataset."""
    from contactbench.datasets.reader import load
    from contactbench.datasets.verify import summary

    try:
        ds = load(path)
        s = summary(ds)
    except DatasetError as exc:
        fail_dataset(exc)
    if as_json:
        console.print_json(json.dumps(s))
        return
    rate = s["planner_success_rate"]
    console.print(f"[bold]{s['root']}[/bold]: {s['kind']} dataset of {s['env_id']} "
                  f"({s['split']}, perturbation {s['perturbation']}"
                  f"{', ' + json.dumps(s['env_kwargs']) if s['env_kwargs'] else ''})",
                  highlight=False)
    console.print(f"episodes {s['episodes']}, frames {s['frames']} "
                  f"({s['frames_per_episode']['min']}-{s['frames_per_episode']['max']} per "
                  f"episode) at {s['fps']:g} fps, {s['bytes'] / 1e6:.2f} MB", highlight=False)
    console.print(f"planner {', '.join(s['planner'])}: success rate "
                  f"{'-' if rate is None else f'{100 * rate:.1f}%'} "
                  f"{s['planner_status']}", highlight=False)
    if s["kind"] == "rollout" and s.get("success_rate") is not None:
        console.print(f"policy {s['policy']}: task success rate {100 * s['success_rate']:.1f}%",
                      highlight=False)
    ft = Table(title="features (per frame)")
    for col in ("name", "dtype", "shape"):
        ft.add_column(col)
    for name, f in s["features"].items():
        ft.add_row(name, f["dtype"], "x".join(map(str, f["shape"])))
    console.print(ft)
    et = Table(title=f"episodes (first {min(episodes, len(ds))} of {len(ds)})")
    for col in ("index", "seed", "frames", "planner status", "iterations", "plan time s"):
        et.add_column(col, justify="right")
    for e in list(ds)[:episodes]:
        p = e.planner
        et.add_row(str(e.index), str(e.seed), str(e.length), p.status,
                   "-" if p.iterations is None else str(p.iterations),
                   "-" if p.time_s is None else f"{p.time_s:.2f}")
    console.print(et)


@dataset_app.command()
def verify(path: Annotated[Path, typer.Argument(help="Dataset folder.")]) -> None:
    """Check schema, checksums and counts; exit 1 with one line per problem when wrong."""
    from contactbench.datasets.verify import verify as check

    if not path.is_dir():
        fail(f"{path} is not a folder; pass a dataset folder written by "
              "`contactbench dataset generate`")
    problems = check(path)
    if problems:
        err = Console(stderr=True)
        err.print(f"[red]{path}: {len(problems)} problem(s)[/red]", highlight=False)
        for p in problems:
            err.print(f"  {p}", highlight=False, soft_wrap=True)
        raise typer.Exit(1)
    m = json.loads((path / "meta" / "contactbench.json").read_text())
    console.print(f"{path}: OK ({m['counts']['episodes']} episodes, {m['counts']['frames']} "
                  f"frames, {len(m['checksums'])} files checksummed)", highlight=False)


@dataset_app.command("export-minari")
def export_minari_cmd(
    path: Annotated[Path, typer.Argument(help="A rollout dataset folder.")],
    dataset_id: Annotated[str, typer.Option(
        help="Minari dataset id, e.g. contactbench/insert-open-loop-v0.")],
    minari_root: Annotated[Path | None, typer.Option(
        help="Minari's datasets folder (MINARI_DATASETS_PATH); default Minari's.")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing Minari dataset.")]
    = False,
) -> None:
    """Write a rollout dataset as a Minari dataset that minari.load_dataset(ID) reads."""
    from contactbench.datasets.minari_export import export_minari

    try:
        where = export_minari(path, dataset_id, root=minari_root, overwrite=overwrite)
    except ValueError as exc:  # DatasetError included
        fail_dataset(exc)
    console.print(f"Minari dataset {dataset_id} written to {where}", highlight=False)


__all__ = ["dataset_app", "fail_dataset", "parse_env_kwargs"]
