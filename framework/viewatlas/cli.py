"""The ``viewatlas`` command line.

Every subcommand turns a user's mistake into one sentence on standard error and exit status 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from viewatlas import __version__
from viewatlas.core.errors import UserError, ViewatlasError

if TYPE_CHECKING:
    from viewatlas.learning.geography import GTModel
    from viewatlas.learning.model import Model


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


DRIVER_CHOICES = ("loop", "coverage", "random", "script")
"""``--driver``'s choices: ``viewatlas.core.config.DRIVERS``, not imported (pydantic is slow to
load, and ``viewatlas --help`` should not wait for it)."""


def _add_driver_options(parser: argparse.ArgumentParser) -> None:
    """The options that choose the world and the drive (see :func:`_driver_values`)."""
    parser.add_argument("--world", metavar="FILE", help="a world file or an embedded world's name")
    parser.add_argument("--driver", choices=DRIVER_CHOICES, help="default: driver.use")
    parser.add_argument("--script", metavar="FILE", help="the command file of the script driver")
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--laps", type=int, metavar="N", help="loop and coverage drivers: laps (default 10)"
    )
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

    p = sub.add_parser("atlas", help="describe a model: its neighbourhoods and T's regions")
    p.add_argument("model", type=Path, metavar="MODEL", help="a model.json or its run folder")
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser("region", help="name regions of T, or group districts again")
    rsub = p.add_subparsers(dest="region_command", metavar="ACTION", required=True)
    r = rsub.add_parser(
        "name", help="name a region: the neighbourhoods of RVs read at a place, or listed"
    )
    r.add_argument("model", type=Path, metavar="MODEL")
    r.add_argument("--name", metavar="NAME", help="the region's name (not with --file)")
    where = r.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--at", metavar="X,Y[,R]", help="RVs read within R (default 0.06 L) of (X, Y)"
    )
    where.add_argument("--neighbourhoods", metavar="IDS", help="neighbourhood ids, e.g. 3,4,7")
    where.add_argument(
        "--file", type=Path, metavar="FILE", help="a TOML file: [regions] NAME = [ids...]"
    )
    r = rsub.add_parser("auto", help="group the neighbourhoods into districts again")
    r.add_argument("model", type=Path, metavar="MODEL")
    r.add_argument("--resolution", type=float, default=1.0, help="Louvain resolution (> 0)")

    p = sub.add_parser("route", help="the cheapest route between two nodes of T (espp)")
    p.add_argument("model", type=Path, metavar="MODEL")
    p.add_argument(
        "--from", dest="source", required=True, metavar="A", help="v<id>, n<id>, a region or world"
    )
    p.add_argument("--to", dest="target", required=True, metavar="B")
    p.add_argument("--solver", choices=("dp", "baseline"), default="dp")
    p.add_argument(
        "--weight",
        choices=("commands", "transitions"),
        default="commands",
        help="what an edge of G costs: its commands (default) or 1 a transition",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser(
        "navigate", help="navigation trials with a model: localise, plan, follow (offscreen)"
    )
    _add_config_options(p)
    p.add_argument("model", type=Path, metavar="MODEL")
    p.add_argument("--trials", type=int, default=100, metavar="N")
    p.add_argument("--seed", type=int, metavar="S", help="default: the model's seed")
    p.add_argument("--out", type=Path, default=Path("runs/navigate"), metavar="DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar, print only errors")

    p = sub.add_parser(
        "replay", help="learn an atlas from a recorded laser log (CARMEN, ROS bag) and judge it"
    )
    p.add_argument("log", type=Path, metavar="LOG", help="a CARMEN log (.log, .gz) or a bag")
    p.add_argument(
        "--format",
        choices=("carmen", "rosbag"),
        help="default: rosbag for .bag files and bag folders, else replay.use",
    )
    p.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="KIND=TOPIC",
        help="rosbag topics: scan=/scan, odom=/odom, reference=/ground_truth",
    )
    _add_config_options(p)
    p.add_argument("--skip-bad", action="store_true", help="skip malformed lines or messages")
    p.add_argument(
        "--reference",
        type=Path,
        metavar="FILE",
        help="a reference trajectory (index timestamp x y theta [kind] per line) for the scans",
    )
    p.add_argument(
        "--resume",
        type=Path,
        metavar="DIR",
        help="continue the killed replay of LOG in DIR from its checkpoint",
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="default: runs/replay, or --resume DIR")
    p.add_argument(
        "--quiet", action="store_true", help="no progress bar, print only errors and notes"
    )

    p = sub.add_parser(
        "sweep",
        help="run a job over many worlds, seeds and configs on Dask (a sweep spec)",
    )
    p.add_argument("spec", type=Path, metavar="SPEC.toml", help="the sweep spec (docs/sweeps.md)")
    p.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: one per core)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a running Dask scheduler to use instead, e.g. tcp://127.0.0.1:8786",
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="default: runs/sweep-<spec's name>")
    p.add_argument("--quiet", action="store_true", help="no progress bar, print only errors")

    p = sub.add_parser("check-plugin", help="run the conformance kit on a plugin")
    p.add_argument(
        "name",
        help="a registered name (e.g. range1d, or sensor:range1d), or an importable plugin module",
    )

    p = sub.add_parser(
        "new-plugin", help="write a plugin package for a slot that passes the kit as written"
    )
    p.add_argument("slot", metavar="SLOT", help="sensor, view_encoder, heavy_change, ...")
    p.add_argument("name", metavar="NAME", help="the name it registers, e.g. my-sonar")
    p.add_argument("--dir", type=Path, metavar="D", help="the package folder (viewatlas-NAME)")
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
    except BrokenPipeError:
        # The reader of the output went away (`viewatlas route ... | head`): stop quietly.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


def _dispatch(args: argparse.Namespace, out: TextIO) -> int:
    # argparse rejects unknown commands, so every name here has a handler.
    handlers = {
        "plugins": _cmd_plugins,
        "render": _cmd_render,
        "drive": _cmd_drive,
        "learn": _cmd_learn,
        "world": _cmd_world,
        "atlas": _cmd_atlas,
        "region": _cmd_region,
        "route": _cmd_route,
        "navigate": _cmd_navigate,
        "replay": _cmd_replay,
        "sweep": _cmd_sweep,
        "check-plugin": _cmd_check_plugin,
        "new-plugin": _cmd_new_plugin,
    }
    return handlers[args.command](args, out)


def _cmd_check_plugin(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.testing import run_cli

    return run_cli(args.name, out)


def _cmd_new_plugin(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.testing.scaffold import PluginNames, new_plugin, select_hint

    written = new_plugin(args.slot, args.name, args.dir)
    folder = written[0].parent
    names = PluginNames(args.name)
    for path in written:
        out.write(f"wrote {path}\n")
    out.write(
        f"next: pip install {folder}; viewatlas check-plugin {args.name}; "
        f"viewatlas learn {select_hint(args.slot, args.name)}\n"
        f"or, without installing: PYTHONPATH={folder} viewatlas check-plugin {names.module}\n"
    )
    return 0


def _cmd_plugins(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.core.config import load_config
    from viewatlas.host import PluginHost
    from viewatlas.runs.effective import describe_effective

    config = load_config(args.config, args.overrides)
    out.write(describe_effective(config, PluginHost()))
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
    from viewatlas.core.config import load_config
    from viewatlas.host import PluginHost
    from viewatlas.runs.runinfo import world_record, write_run_info
    from viewatlas.runs.session import Session
    from viewatlas.world.pose import Pose
    from viewatlas.world.world import load_world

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
        world=world_record(world),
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


def _figure(value: object) -> str:
    """A report's figure for a summary line: three decimals (0.027, 1.0), ``n/a`` for none."""
    if value is None:
        return "n/a"
    return str(round(value, 3)) if isinstance(value, float) else str(value)


def _cmd_learn(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.core.config import load_config
    from viewatlas.runs.learn import LearnRun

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
            f"{report['loop_closures']} (precision {_figure(report['loop_closure_precision'])}), "
            f"merges {report['merges']} (precision {_figure(report['merge_precision'])})\n"
        )
        for path in written:
            out.write(f"wrote {path}\n")
    return 0


def _cmd_drive(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.core.config import load_config
    from viewatlas.host import PluginHost
    from viewatlas.runs.runinfo import world_record, write_run_info
    from viewatlas.runs.session import Session
    from viewatlas.world.drivers import make_driver
    from viewatlas.world.world import load_world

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
        world=world_record(world),
    )
    written += session.close(args.out)
    if not args.quiet:
        out.write(f"drove {commands} commands ({driver.laps_done} laps)\n")
        for path in written:
            out.write(f"wrote {path}\n")
    return 0


def _cmd_world(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.world.world import describe_world, load_world

    if args.world_command == "random":
        from viewatlas.core.limits import MAX_OBSTACLES
        from viewatlas.world.worldgen import random_world, write_world

        if args.seed < 0 or not 0 <= args.obstacles <= MAX_OBSTACLES or not args.size > 0:
            raise UserError(
                f"--seed must be >= 0, --obstacles from 0 to {MAX_OBSTACLES} and --size > 0."
            )
        world = random_world(args.seed, size=args.size, obstacles=args.obstacles)
        header = f"A random world made by `viewatlas world random --seed {args.seed}`."
        path = write_world(world, args.out, header)
        out.write(f"wrote {path}: {describe_world(load_world(path))}\n")
        return 0
    from viewatlas.core.config import load_config
    from viewatlas.core.contracts import CommandLimits
    from viewatlas.world.drivers import check_drivable

    world = load_world(args.file)
    robot = load_config().data["robot"]
    limits = CommandLimits.for_world(world.size, robot["max_turn_deg"], robot["max_move_fraction"])
    check_drivable(world, limits, where=str(args.file))
    out.write(f"{args.file}: valid, every route drivable: {describe_world(world)}\n")
    return 0


def _open_gt_model(path: Path, weight: str = "commands") -> tuple[Model, GTModel]:
    from viewatlas.learning.geography import gt_model
    from viewatlas.learning.model import load_model

    model = load_model(path)
    return model, gt_model(model, weight=weight)


def _cmd_atlas(args: argparse.Namespace, out: TextIO) -> int:
    _, gt = _open_gt_model(args.model)
    described = gt.describe()
    if args.json:
        out.write(json.dumps(described, indent=2) + "\n")
        return 0
    out.write(
        f"{len(gt.atlas.views)} RVs in {len(described['neighbourhoods'])} neighbourhoods, "
        f"{gt.graph.number_of_edges()} transitions in G\n"
    )
    out.write("neighbourhood  RVs  entrances  exits\n")
    for n in described["neighbourhoods"]:
        ins = " ".join(f"n{a}/v{b}" for a, b in n["entrances"]) or "-"
        outs = " ".join(f"n{a}/v{b}" for a, b in n["exits"]) or "-"
        out.write(f"n{n['id']:<12} {n['views']:>4}  from {ins}  to {outs}\n")
    out.write("regions of T (under world):\n")
    for r in described["regions"]:
        kind = "named" if r["named"] else "district"
        ids = ", ".join(f"n{i}" for i in r["neighbourhoods"])
        out.write(f"  {r['name']} ({kind}): {ids}\n")
    return 0


def _save_regions(path: Path, model: Model, gt: GTModel) -> Path:
    from viewatlas.learning.geography import with_geography
    from viewatlas.learning.model import MODEL_FILE, save_model

    target = path / MODEL_FILE if path.is_dir() else path
    return save_model(target, with_geography(model, gt))


def _cmd_region(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.learning.geography import Geography

    model, gt = _open_gt_model(args.model)
    if args.region_command == "auto":
        if not args.resolution > 0:
            raise UserError(f"--resolution must be > 0, not {args.resolution}.")
        regrouped = Geography.automatic(gt.atlas, gt.seed, args.resolution)
        gt.geography = Geography(regrouped.districts, gt.geography.named)
        path = _save_regions(args.model, model, gt)
        out.write(
            f"grouped {len(gt.atlas)} neighbourhoods into {len(regrouped.districts)} "
            f"districts; wrote {path}\n"
        )
        return 0
    named = _named_regions(args, model, gt)
    for name, ids in named.items():
        region = gt.name_region(name, ids)
        out.write(f"region {region.name}: {', '.join(f'n{i}' for i in region.neighbourhoods)}\n")
    path = _save_regions(args.model, model, gt)
    out.write(f"wrote {path}\n")
    return 0


def _named_regions(args: argparse.Namespace, model: Model, gt: GTModel) -> dict[str, list[int]]:
    """The regions ``region name`` was asked to name: {name: neighbourhood ids}."""
    if args.file is not None:
        if args.name:
            raise UserError("--name and --file exclude each other: the file names its regions.")
        return _regions_file(args.file)
    if not args.name:
        raise UserError("region name needs --name NAME (or --file FILE).")
    if args.neighbourhoods is not None:
        try:
            ids = [int(t) for t in args.neighbourhoods.replace("n", "").split(",") if t.strip()]
        except ValueError:
            raise UserError(
                f"--neighbourhoods {args.neighbourhoods!r} must be ids such as 3,4,7."
            ) from None
        return {args.name: ids}
    from viewatlas.truth.supervisor import model_world, neighbourhoods_at, rv_poses

    world = model_world(model)
    parts = args.at.split(",")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise UserError(f"--at {args.at!r} must be X,Y or X,Y,R (numbers, R > 0).")
    radius = values[2] if len(values) == 3 else 0.06 * world.size
    if radius <= 0:
        raise UserError(f"--at radius must be > 0, not {radius:g}.")
    poses = rv_poses(model, gt.atlas, world)
    ids = neighbourhoods_at(gt.atlas, poses, values[0], values[1], radius)
    if not ids:
        raise UserError(
            f"no RV was read within {radius:g} of ({values[0]:g}, {values[1]:g}) in world "
            f"{world.name!r}: give a larger radius or another place."
        )
    return {args.name: ids}


def _regions_file(path: Path) -> dict[str, list[int]]:
    import tomllib

    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"regions file {path} does not exist.") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"regions file {path} cannot be read: {exc}.") from None
    table = data.get("regions")
    if not isinstance(table, dict) or not table:
        raise UserError(f"regions file {path} needs a [regions] table of NAME = [ids].")
    regions: dict[str, list[int]] = {}
    for name, ids in table.items():
        if not isinstance(ids, list) or not all(
            isinstance(i, int) and not isinstance(i, bool) for i in ids
        ):
            raise UserError(
                f"regions file {path}: regions.{name} must be a list of neighbourhood ids."
            )
        regions[name] = ids
    return regions


def _cmd_route(args: argparse.Namespace, out: TextIO) -> int:
    _, gt = _open_gt_model(args.model, args.weight)
    answer = gt.route(args.source, args.target, args.solver)
    if args.json:
        data = (
            {"cost": None, "neighbourhoods": [], "views": [], "commands": [], "route": False}
            if answer is None
            else {**answer.to_dict(), "route": True}
        )
        out.write(json.dumps(data, indent=2) + "\n")
        return 0
    if answer is None:
        out.write(f"no route from {args.source} to {args.target}: G has no path between them\n")
        return 0
    unit = "commands" if args.weight == "commands" else "transitions"
    out.write(f"cost {answer.cost:g} {unit} from {args.source} to {args.target}\n")
    out.write("neighbourhoods: " + " -> ".join(f"n{n}" for n in answer.neighbourhoods) + "\n")
    out.write("RVs: " + " -> ".join(f"v{v}" for v in answer.views) + "\n")
    for (u, v), edge in zip(
        zip(answer.views, answer.views[1:], strict=False), answer.commands, strict=True
    ):
        shown = ", ".join(f"turn {math.degrees(t):+.2f} deg move {m:.3f}" for t, m in edge)
        out.write(f"  v{u} -> v{v}: {shown or 'no command recorded'}\n")
    return 0


def _cmd_navigate(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.core.config import load_config
    from viewatlas.runs.navigate import NavigationRun

    table = load_config(args.config, args.overrides).data["navigation"]
    run = NavigationRun(
        args.model,
        args.out,
        trials=args.trials,
        seed=args.seed,
        navigation=table,
        progress=not args.quiet,
        command=["viewatlas", *args.argv],
    )
    written = run.run()
    if not args.quiet:
        report = run.report()
        out.write(
            f"{report['successes']} of {report['trials']} trials reached the goal (success rate "
            f"{report['success_rate']:.2f}, SPL {report['spl']:.2f}, {report['mean_steps']:.1f} "
            "steps a trial)\n"
        )
        for path in written:
            out.write(f"wrote {path}\n")
    return 0


def _cmd_replay(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.core.config import load_config
    from viewatlas.runs.replay import NAMED_CONFIG, ReplayRun

    log: Path = args.log
    if not log.exists():
        raise UserError(f"log {log} does not exist.")
    if args.reference is not None and not args.reference.is_file():
        raise UserError(f"reference {args.reference} does not exist or is not a file.")
    values: dict[str, object] = {}
    fmt = args.format
    if fmt is None and (log.is_dir() or log.suffix == ".bag"):
        fmt = "rosbag"
    if fmt is not None:
        values["replay.use"] = fmt
    for item in args.topic:
        kind, sep, topic = item.partition("=")
        if not sep or kind not in ("scan", "odom", "reference") or not topic:
            raise UserError(f"--topic {item!r} must be scan=TOPIC, odom=TOPIC or reference=TOPIC.")
        values[f"replay.{kind}_topic"] = topic
    config = load_config(args.config, args.overrides, named=NAMED_CONFIG)
    if values:
        config = config.with_values(values, "the command line")
    run = ReplayRun(
        config,
        log,
        args.out or args.resume or Path("runs/replay"),
        skip_bad=args.skip_bad,
        reference=args.reference,
        resume=args.resume,
        progress=not args.quiet,
        command=["viewatlas", *args.argv],
    )
    written = run.run()
    if not args.quiet:
        report = run.report()
        skipped = f", {report['skipped']} malformed skipped" if args.skip_bad else ""
        judged = (
            f"(precision {_figure(report['loop_closure_precision'])}), revisit recall "
            f"{_figure(report['revisit_recall'])} of {report['revisits']} revisits"
            if report["reference"] is not None
            else "(not judged: no reference poses)"
        )
        out.write(
            f"replayed {report['scans']} scans{skipped}: {report['views']} views in "
            f"{report['neighbourhoods_active']} neighbourhoods; loop closures "
            f"{report['loop_closures']} {judged}\n"
        )
        for path in written:
            out.write(f"wrote {path}\n")
    return 0


def _cmd_sweep(args: argparse.Namespace, out: TextIO) -> int:
    from viewatlas.runs.sweep import Sweep

    spec: Path = args.spec
    if not spec.is_file():
        raise UserError(f"sweep spec {spec} does not exist or is not a file.")
    if args.scheduler is not None and args.workers is not None:
        raise UserError("--workers sizes the local cluster; with --scheduler, start the workers.")
    out_dir: Path = args.out or Path("runs") / f"sweep-{spec.stem}"
    sweep = Sweep(
        spec,
        out_dir,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.quiet,
        command=["viewatlas", *args.argv],
    )
    written = sweep.run()
    outcomes = list(sweep.outcomes.values())
    failed = [o for o in outcomes if o.status == "failed"]
    if not args.quiet:
        out.write(
            f"{len(outcomes)} cells: {len(outcomes) - len(failed)} done, {len(failed)} failed, "
            f"{sweep.skipped} already finished before this run\n"
        )
        for outcome in failed:
            out.write(f"failed {outcome.cell.name}: {outcome.error}\n")
        for path in written:
            out.write(f"wrote {path}\n")
    return 1 if failed else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
