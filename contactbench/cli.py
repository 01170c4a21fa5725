"""The ``contactbench`` command."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from contactbench import __version__

app = typer.Typer(help="contactbench: contact-rich manipulation benchmark.",
                  no_args_is_help=True, add_completion=False)
bench_app = typer.Typer(help="Speed and quality benchmarks.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")
# Tables stay readable when piped (rich falls back to 80 columns otherwise).
console = Console(width=None if Console().is_terminal else 120)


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


def _fail(message: str) -> None:
    """Bad input: one clear line on stderr and exit code 2, no traceback."""
    Console(stderr=True).print(f"[red]error:[/red] {message}")
    raise typer.Exit(2)


def registered_env_ids() -> list[str]:
    """Env ids in Gymnasium's registry under the ``contactbench/`` namespace."""
    import gymnasium

    return sorted(k for k in gymnasium.registry if k.startswith("contactbench/"))


@app.command()
def envs() -> None:
    """List the registered environment ids."""
    ids = registered_env_ids()
    if not ids:
        console.print("No contactbench environments are registered in this version.")
        return
    for env_id in ids:
        console.print(env_id)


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
            _fail(str(exc))
        result = None
        if speed:
            progress.update(task, description="speed figures")
            result = gb.speed_benchmark(repeats=repeats)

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
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(gb.as_json(result, rows), indent=2))
        console.print(f"wrote {json_path}")


if __name__ == "__main__":
    app()
