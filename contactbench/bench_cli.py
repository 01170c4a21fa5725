"""``contactbench bench``: speed and quality benchmarks (geometry, envs, STOCS, grasps)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from contactbench.console import EXIT_INTERRUPTED, fail, make_console, write_json

bench_app = typer.Typer(help="Speed and quality benchmarks.", no_args_is_help=True)
console = make_console(120)


def registered_env_ids() -> list[str]:
    """Env ids in Gymnasium's registry under the ``contactbench/`` namespace."""
    import gymnasium

    return sorted(k for k in gymnasium.registry if k.startswith("contactbench/"))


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


def check_env_ids(ids: str | None) -> list[str]:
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

    chosen = check_env_ids(ids)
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

    check_env_ids(env_id)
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
            write_json(console, json_path, {"tasks": rows, **suite.summarise(rows)}, quiet=True)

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
    write_json(console, json_path, payload)
    if interrupted:
        console.print("interrupted: the rows of the tasks done so far were kept")
        raise typer.Exit(EXIT_INTERRUPTED)


@bench_app.command("grasps")
def bench_grasps(
    json_path: Annotated[Path | None, typer.Option(
        "--json", help="Write {planner: {hold_success_rate, time_mean_s, grasps}} here.")]
    = None,
    planners: Annotated[str, typer.Option(
        help="Comma-separated: ipcc (3-finger), ipcc_panda, sampling (Panda).")]
    = "ipcc,ipcc_panda,sampling",
    starts: Annotated[int, typer.Option(min=1, help="Starts (seeds) per object.")] = 4,
    time_limit: Annotated[float, typer.Option(min=1.0, help="IPCC seconds per start.")]
    = 60.0,
) -> None:
    """Planned grasps in physics: IPCC vs antipodal sampling, held after lift and shakes."""
    from rich.progress import Progress

    from contactbench import grasp_bench

    names = [p.strip() for p in planners.split(",") if p.strip()]
    total = len(names) * starts * len(grasp_bench.objects())
    with Progress(console=console, transient=True) as progress:
        bar = progress.add_task("grasps", total=total)

        def step(row: dict) -> None:
            progress.update(bar, advance=1, description=(
                f"{row['planner']} {row['object']} #{row['start']}: {row['status']}, "
                f"{'held' if row['held'] else 'not held'}"))

        try:
            out = grasp_bench.run(names, starts=starts, time_limit=time_limit, progress=step)
        except ValueError as exc:
            progress.stop()
            fail(str(exc))
    table = Table(title=f"Grasps in physics (pybullet hold test), {starts} starts x "
                        f"{len(grasp_bench.objects())} objects")
    for col in ("planner", "trials", "planned", "held", "plan time s (mean)",
                "(successes)"):
        table.add_column(col, justify="left" if col == "planner" else "right")
    for name, r in out.items():
        ts = r["time_mean_success_s"]
        table.add_row(name, str(r["trials"]), f"{100 * r['plan_success_rate']:.0f}%",
                      f"{100 * r['hold_success_rate']:.0f}%", f"{r['time_mean_s']:.2f}",
                      "-" if ts is None else f"{ts:.2f}")
    console.print(table)
    write_json(console, json_path, out)


@bench_app.command("train")
def bench_train(
    env_id: Annotated[str, typer.Option("--env", help="Env id, e.g. contactbench/Insert-v0.")],
    method: Annotated[str, typer.Option(
        help="rl, rrl, pcip, pcip-np, pcip-nc or pcip-nw (thesis Table 7.3).")] = "pcip",
    iterations: Annotated[int, typer.Option(min=1, help="PPO iterations timed.")] = 3,
    budget: Annotated[str, typer.Option(help="Budget whose env count and horizon are used.")]
    = "cpu-small",
    num_envs: Annotated[int | None, typer.Option(
        "--num-envs", min=1, help="Env processes (default: the budget's).")] = None,
    rollout_threads: Annotated[int, typer.Option(
        "--rollout-threads", min=0,
        help="Torch threads while acting (0: torch's default, one per core).")] = 1,
    update_threads: Annotated[int, typer.Option(
        "--update-threads", min=0,
        help="Torch threads in the PPO update (0: torch's default).")] = 0,
    json_path: Annotated[Path | None, typer.Option(
        "--json", help="Write {train_steps_per_s, raw_steps_per_s, ...} here.")] = None,
) -> None:
    """Training env steps per second beside the same vector env's raw rate, in one run."""
    from rich.progress import Progress

    from contactbench.console import requires_extra
    from contactbench.geometry.benchmark import machine_info

    with requires_extra("train"):
        from contactbench.policies.runner import TorchThreads
        from contactbench.policies.throughput import train_throughput

    check_env_ids(env_id)
    with Progress(console=console, transient=True) as progress:
        bar = progress.add_task("raw vector env", total=None)

        def step(label: str) -> None:
            progress.update(bar, advance=1, description=label)

        try:
            threads = TorchThreads(rollout=rollout_threads or None,
                                   update=update_threads or None)
            r = train_throughput(env_id, method, iterations=iterations, budget=budget,
                                 num_envs=num_envs, threads=threads, progress=step)
        except ValueError as exc:
            progress.stop()
            fail(str(exc))
    table = Table(title=f"{method} on {env_id}: {r['num_envs']} env processes, "
                        f"{r['env_steps']} env steps ({iterations} iterations)")
    for col in ("", "env steps/s"):
        table.add_column(col, justify="left" if not col else "right")
    table.add_row("raw vector env, random actions (two runs)",
                  f"{r['raw_steps_per_s']:.0f} ({', '.join(f'{x:.0f}' for x in r['raw_runs'])})")
    table.add_row("training loop", f"{r['train_steps_per_s']:.0f}")
    table.add_row("training / raw", f"{100 * r['ratio']:.0f}%")
    console.print(table)
    console.print("training time per phase: " + ", ".join(
        f"{k.removesuffix('_s')} {100 * v:.0f}%" for k, v in r["phase_share"].items()))
    r["machine"] = machine_info()
    write_json(console, json_path, r)


# -- eval ----------------------------------------------------------------------------------
