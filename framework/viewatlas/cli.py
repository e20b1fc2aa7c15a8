"""The ``viewatlas`` command line.

Every subcommand turns a user's mistake into one sentence on standard error and exit status 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from viewatlas import __version__
from viewatlas.errors import UserError, ViewatlasError


def _add_config_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", type=Path, metavar="FILE", help="a TOML file overriding the default config"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one config value, e.g. --set sensor.beams=360 (repeatable)",
    )


def _add_driver_options(parser: argparse.ArgumentParser) -> None:
    """The options that choose the world and the drive (see :func:`_driver_values`)."""
    parser.add_argument("--world", metavar="FILE", help="a world file or an embedded world's name")
    parser.add_argument(
        "--driver", choices=("loop", "random", "script"), help="default: driver.use"
    )
    parser.add_argument("--script", metavar="FILE", help="the command file of the script driver")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--laps", type=int, metavar="N", help="loop driver: laps (default 10)")
    group.add_argument("--steps", type=int, metavar="N", help="commands to drive")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``viewatlas``."""
    parser = argparse.ArgumentParser(
        prog="viewatlas",
        description="Coordinate-free navigation knowledge from a flow of 1D range views.",
    )
    parser.add_argument("--version", action="version", version=f"viewatlas {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("plugins", help="list every slot, its implementations and the selected one")
    _add_config_options(p)

    p = sub.add_parser(
        "render", help="write supervisor.png and range.png of the robot at one pose, offscreen"
    )
    _add_config_options(p)
    p.add_argument("--world", metavar="FILE", help="a world file or an embedded world's name")
    p.add_argument(
        "--pose", metavar="X,Y,DEG", help="the robot's pose (default: the world's start)"
    )
    p.add_argument("--out", type=Path, default=Path("runs/render"), metavar="DIR")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")

    p = sub.add_parser(
        "drive", help="drive the robot with a driver, sensing after every command, offscreen"
    )
    _add_config_options(p)
    _add_driver_options(p)
    p.add_argument("--out", type=Path, default=Path("runs/drive"), metavar="DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar, print only errors")

    p = sub.add_parser(
        "learn", help="train the memory, drive the robot and learn the atlas (the main job)"
    )
    _add_config_options(p)
    _add_driver_options(p)
    p.add_argument("--seed", type=int, metavar="S", help="the run's seed (default: seed)")
    p.add_argument("--resume", type=Path, metavar="DIR", help="continue from DIR's model.json")
    p.add_argument("--out", type=Path, metavar="DIR", help="default: runs/learn, or --resume DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar, print only errors")

    p = sub.add_parser("world", help="make or check world files")
    wsub = p.add_subparsers(dest="world_command", metavar="ACTION", required=True)
    w = wsub.add_parser("random", help="write a random valid world with a loop route")
    w.add_argument("--seed", type=int, required=True)
    w.add_argument("--out", type=Path, required=True, metavar="FILE")
    w.add_argument("--size", type=float, default=100.0)
    w.add_argument("--obstacles", type=int, default=7)
    w = wsub.add_parser("check", help="validate a world file")
    w.add_argument("file", metavar="FILE")

    p = sub.add_parser("check-plugin", help="run the conformance kit on a plugin")
    p.add_argument("name", help="a registered name (e.g. range1d, or sensor:range1d)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        return _dispatch(args, sys.stdout)
    except UserError as exc:
        if args.debug:
            raise
        print(f"viewatlas: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except ViewatlasError as exc:
        if args.debug:
            raise
        print(f"viewatlas: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("viewatlas: interrupted", file=sys.stderr)
        return 130


def _dispatch(args: argparse.Namespace, out: TextIO) -> int:
    if args.command == "plugins":
        return _cmd_plugins(args, out)
    if args.command == "render":
        return _cmd_render(args, out)
    if args.command == "drive":
        return _cmd_drive(args, out)
    if args.command == "learn":
        return _cmd_learn(args, out)
    if args.command == "world":
        return _cmd_world(args, out)
    if args.command == "check-plugin":
        from viewatlas.testing import run_cli

        return run_cli(args.name, out)
    raise AssertionError(args.command)  # argparse rejects unknown commands


def _cmd_plugins(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.config import load_config
    from viewatlas.host import PluginHost
    from viewatlas.registry import MULTI_SLOTS, SLOTS

    config = load_config(args.config, args.overrides)
    host = PluginHost()
    for slot in SLOTS:
        selected = config.selected(slot)
        kind = "ordered list" if slot in MULTI_SLOTS else "one"
        out.write(f"{slot} ({kind}; selected: {', '.join(selected) or 'none'})\n")
        registry = host.registry(slot)
        if not len(registry):
            out.write("    (no implementation registered)\n")
        for impl in registry:
            mark = "*" if impl.name in selected else " "
            prov = impl.provenance
            dist = f"{prov.distribution} {prov.version}" if prov.distribution else "no distribution"
            out.write(f"  {mark} {impl.name:<18} {impl.module}  [{dist}]\n")
            if impl.summary:
                out.write(f"      {impl.summary}\n")
            options = impl.default_options()
            if options:
                shown = ", ".join(f"{k}={v!r}" for k, v in options.items())
                out.write(f"      options: {shown}\n")
        for name in selected:
            if name not in registry and ":" not in name:
                from viewatlas.registry import unknown_name_message

                out.write(f"  ! {unknown_name_message(slot, name, registry.names())}\n")
    out.write("* = selected by the configuration\n")
    return 0


def parse_pose(text: str) -> tuple[float, float, float]:
    """Parse ``X,Y,DEG`` (the heading in degrees) into three floats.

    Raises:
        UserError: not three finite numbers.
    """
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise UserError(f"--pose {text!r} must be three numbers X,Y,DEG.")
    return values[0], values[1], values[2]


def _cmd_render(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.config import load_config
    from viewatlas.host import PluginHost
    from viewatlas.runinfo import write_run_info
    from viewatlas.sim.pose import Pose
    from viewatlas.sim.session import Session
    from viewatlas.sim.world import load_world

    config = load_config(args.config, args.overrides)
    if args.world:
        config = config.with_values({"world": args.world})
    pose = Pose.from_degrees(*parse_pose(args.pose)) if args.pose else None
    world = load_world(config.data["world"])
    host = PluginHost()
    session = Session(config, host, world)
    if pose is not None:
        session.simulator.reset(pose)
    session.sense()
    out_dir: Path = args.out
    written = write_run_info(
        out_dir,
        config,
        host,
        command=["viewatlas", *args.argv],
        plugins=session.describe_plugins(),
        world={"name": world.name, "source": str(world.source) if world.source else None},
    )
    written += session.close(out_dir)
    if not args.quiet:
        for path in written:
            out.write(f"wrote {path}\n")
    return 0


def _driver_values(args: argparse.Namespace) -> dict[str, object]:
    """The config values that --world, --driver, --script, --laps and --steps set."""
    values: dict[str, object] = {}
    if args.world:
        values["world"] = args.world
    if args.driver:
        values["driver.use"] = args.driver
    if args.script:
        values["driver.script"] = args.script
    for key in ("laps", "steps"):
        number = getattr(args, key)
        if number is not None:
            if number <= 0:
                raise UserError(f"--{key} must be a positive number, not {number}.")
            values[f"driver.{key}"] = number
            values["driver.steps" if key == "laps" else "driver.laps"] = 0
    return values


def _cmd_learn(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.config import load_config
    from viewatlas.sim.learn_run import LearnRun

    values = _driver_values(args)
    if args.seed is not None:
        values["seed"] = args.seed
    config = load_config(args.config, args.overrides)
    if values:
        config = config.with_values(values)
    out_dir: Path = args.out or args.resume or Path("runs/learn")
    run = LearnRun(
        config,
        out_dir,
        resume=args.resume,
        progress=not args.quiet,
        command=["viewatlas", *args.argv],
    )
    written = run.run()
    if not args.quiet:
        report = run.report()
        out.write(
            f"learnt {report['views']} views in {report['neighbourhoods_active']} neighbourhoods "
            f"over {report['steps']} commands ({report['laps']} laps); loop closures "
            f"{report['loop_closures']} (precision {report['loop_closure_precision']}), "
            f"merges {report['merges']} (precision {report['merge_precision']})\n"
        )
        for path in written:
            out.write(f"wrote {path}\n")
    return 0


def _cmd_drive(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.config import load_config
    from viewatlas.host import PluginHost
    from viewatlas.runinfo import write_run_info
    from viewatlas.sim.drivers import make_driver
    from viewatlas.sim.session import Session
    from viewatlas.sim.world import load_world

    values = _driver_values(args)
    config = load_config(args.config, args.overrides)
    if values:
        config = config.with_values(values)
    world = load_world(config.data["world"])
    host = PluginHost()
    session = Session(config, host, world)
    driver = make_driver(config, world, session.simulator, session.limits)
    steps = int(config.data["driver"]["steps"])
    commands = session.drive(driver, total=steps or None, progress=not args.quiet)
    written = write_run_info(
        args.out,
        config,
        host,
        command=["viewatlas", *args.argv],
        plugins=session.describe_plugins(),
        world={"name": world.name, "source": str(world.source) if world.source else None},
    )
    written += session.close(args.out)
    if not args.quiet:
        out.write(f"drove {commands} commands ({driver.laps_done} laps)\n")
        for path in written:
            out.write(f"wrote {path}\n")
    return 0


def _cmd_world(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.sim.world import describe_world, load_world

    if args.world_command == "random":
        from viewatlas.sim.worldgen import random_world, write_world

        if args.obstacles < 0 or not args.size > 0:
            raise UserError("--obstacles must be >= 0 and --size > 0.")
        world = random_world(args.seed, size=args.size, obstacles=args.obstacles)
        header = f"A random world made by `viewatlas world random --seed {args.seed}`."
        path = write_world(world, args.out, header)
        out.write(f"wrote {path}: {describe_world(load_world(path))}\n")
        return 0
    world = load_world(args.file)
    out.write(f"{args.file}: valid: {describe_world(world)}\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
