"""The `graspexp` command line. Each command parses its options, loads configuration and calls
one function; GraspexpError becomes one line on stderr and exit status 2."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from graspexp.errors import GraspexpError

app = typer.Typer(
    name="graspexp",
    help="Learning grasp affordance densities in a MuJoCo simulation (Detry et al.).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
density_app = typer.Typer(help="Build, inspect and draw grasp densities.", no_args_is_help=True)
app.add_typer(density_app, name="density")


def _echo(text: str) -> None:
    typer.echo(text)


@density_app.command("demo")
def density_demo(
    out: Path = typer.Option(Path("runs/demo"), help="Folder for the picture and the density."),
    seed: int = typer.Option(0, help="Seed of the random particles and samples."),
) -> None:
    """Build a small density, sample and evaluate it, and draw a 2-D slice (paper, Figure 3)."""
    from graspexp.density_demo import run_demo

    for line in run_demo(out, seed):
        _echo(line)


@app.command("replay")
def replay_cmd(
    log: Path = typer.Argument(..., metavar="LOG.mcap", help="A run's trials.mcap."),
    out: Path = typer.Option(None, "--out", help="Rerun recording to write (default LOG.rrd)."),
    spawn: bool = typer.Option(False, "--spawn", help="Open a Rerun viewer instead."),
    mesh: bool = typer.Option(True, "--mesh/--no-mesh", help="Draw the object's mesh."),
) -> None:
    """Replay a log in Rerun: robot links, object (true, estimated), grasp, F/T, FSM state."""
    from graspexp.replay import replay

    for line in replay(log, out, spawn=spawn, mesh=mesh).lines():
        typer.echo(line)


@app.command("scene")
def scene_cmd(
    obj: str = typer.Argument(..., metavar="OBJECT", help="pan, knife, basket or a config path."),
    xml: Path = typer.Option(None, "--xml", help="Write the assembled MJCF here."),
    image: Path = typer.Option(None, "--image", help="Render a camera view to this PNG."),
    camera: str = typer.Option("stereo_left", "--camera", help="Camera of --image."),
    seed: int = typer.Option(0, help="Seed of the random drop that places the object."),
) -> None:
    """Build the simulated platform with OBJECT dropped in the workspace; write MJCF or PNG."""
    from graspexp.scene import scene_command

    for line in scene_command(obj, xml=xml, image=image, camera=camera, seed=seed):
        typer.echo(line)


def main() -> None:
    """Console entry point: typed errors become one line and exit status 2.

    Typer's standalone mode already prints usage errors in one block with exit status 2.
    """
    try:
        app()
    except GraspexpError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
