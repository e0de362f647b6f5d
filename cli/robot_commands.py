"""Robot workspace commands: new-robot, robots, interfaces, check."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from uniact_adapt.describe import describe_interfaces, describe_templates
from uniact_adapt.scaffold import UrdfArm, new_robot
from uniact_adapt_cli.app import app


def _names(text: str | None) -> list[str]:
    return [n.strip() for n in text.split(",") if n.strip()] if text else []


def _joint_values(text: str | None) -> dict[str, float]:
    """`JOINT=VALUE,JOINT=VALUE` as a mapping; a malformed entry is a bad parameter."""
    values = {}
    for entry in _names(text):
        name, _, value = (part.strip() for part in entry.partition("="))
        try:
            if not name:
                raise ValueError(entry)
            values[name] = float(value)  # float("") fails too: an entry without "="
        except ValueError:
            raise typer.BadParameter(
                f"--rest-posture entry {entry!r} is not JOINT=VALUE (radians, or metres for a sliding joint)"
            ) from None
    return values


@app.command("new-robot")
def new_robot_command(
    name: str = typer.Argument(..., help="Robot name; a template name (see `uniact-adapt robots`) uses that template."),
    interface: str | None = typer.Option(
        None, help="Control interface (see `uniact-adapt interfaces`), or raw with --dataset; default: the template's."
    ),
    template: str | None = typer.Option(None, help="Start from this template."),
    urdf: Path | None = typer.Option(None, help="Declare the robot from a URDF file instead of a template."),
    tcp_frame: str | None = typer.Option(None, help="With --urdf: the tool centre point link/frame."),
    arm_joints: str | None = typer.Option(None, help="With --urdf: arm joints, comma-separated, base to tip."),
    gripper_joints: str | None = typer.Option(None, help="With --urdf: finger joints, comma-separated."),
    rest_posture: str | None = typer.Option(
        None, help="With --urdf: where joints no arm commands are held, JOINT=VALUE,... (the others at 0)."
    ),
    head: str = typer.Option("mlp", help="Head type: mlp or act."),
    act_size: str = typer.Option(
        "cpu", help="Sizes of head.yaml's act: block: cpu (trains on a laptop CPU) or paper (UniAct's, for a GPU)."
    ),
    mlp_recipe: str = typer.Option(
        "closed_loop",
        help="MLP head.yaml: closed_loop (every camera + proprio, 512-512, 16-step chunks, ensembling) or paper (the official UniAct MLP head).",
    ),
    out: Path | None = typer.Option(None, help="Workspace folder (default: ./NAME)."),
    force: bool = typer.Option(False, "--force", help="Rewrite the workspace files of an existing folder."),
    dataset: Path | None = typer.Option(
        None, help="With --interface raw: the LeRobot dataset whose cameras, state and action (as they stand) the robot has."
    ),
) -> None:
    """Write a validated robot workspace (robot spec, head, task and feature configs, README)."""
    urdf_arm = None
    if urdf is not None:
        missing = [flag for flag, value in (("--tcp-frame", tcp_frame), ("--arm-joints", arm_joints)) if not value]
        if missing:
            raise typer.BadParameter(f"--urdf needs {' and '.join(missing)}")
        urdf_arm = UrdfArm(
            urdf=urdf,
            tcp_frame=tcp_frame,
            arm_joints=_names(arm_joints),
            gripper_joints=_names(gripper_joints),
            rest_posture=_joint_values(rest_posture),
        )
    elif tcp_frame or arm_joints or gripper_joints or rest_posture:
        raise typer.BadParameter("--tcp-frame, --arm-joints, --gripper-joints and --rest-posture go with --urdf")
    folder = new_robot(
        name,
        interface=interface,
        template=template,
        urdf=urdf_arm,
        head=head,
        act_size=act_size,
        mlp_recipe=mlp_recipe,
        out=out,
        force=force,
        dataset=dataset,
    )
    typer.echo(f"wrote robot workspace {folder} (next steps: {folder / 'README.md'})")


@app.command("robots")
def robots_command(as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")) -> None:
    """List the robot templates."""
    templates = describe_templates()
    if as_json:
        typer.echo(json.dumps({"templates": templates}))
        return
    for item in templates:
        typer.echo(
            f"{item['name']:<18} {item['arms']} arm(s), {item['dof']} joints, cameras: {', '.join(item['cameras'])}; default interface {item['interface']}"
        )


@app.command("interfaces")
def interfaces_command(
    robot: str = typer.Option("airbot", help="Template or workspace folder whose dimension names to show."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """List the control interfaces and the name of every action dimension."""
    described = describe_interfaces(robot)
    if as_json:
        typer.echo(json.dumps(described))
        return
    typer.echo(described["conventions"])
    for item in described["interfaces"]:
        typer.echo(f"{item['name']} ({item['action_dim']} dims on {item['robot']}): {item['summary']}")
        typer.echo(f"  frame: {item['frame']}; rotation: {item['rotation']}; {'relative' if item['relative'] else 'absolute'}")
        typer.echo(f"  [{', '.join(item['action_names'])}]\n")


@app.command("check")
def check_command(
    workspace: Path = typer.Argument(..., help="Robot workspace folder (from `uniact-adapt new-robot`)."),
    seeds: int = typer.Option(10, min=1, help="Run the scripted expert on seeds 0..N-1."),
    out: Path | None = typer.Option(None, help="Folder for the camera views check-<camera>.png (default: WORKSPACE/check)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Check a workspace before collecting: gripper opening, top-down region and IK success, camera
    views with the region drawn, a verdict per task and the expert's success, with advice on what
    to change. Exit status 0 when the workspace's task can run and its expert succeeds on at least
    90% of the seeds, else 1."""
    from uniact_adapt.check import check_workspace
    from uniact_adapt.workspace import load_workspace

    report = check_workspace(load_workspace(workspace), seeds=seeds, out=out or workspace / "check", progress=not as_json)
    typer.echo(json.dumps(report.to_json()) if as_json else report.summary())
    if not report.ok:
        raise typer.Exit(1)
