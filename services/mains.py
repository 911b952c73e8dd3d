"""Service mains: a sensor, the controller, an estimator and a task's evaluator, live.

Each builds its part from the registry and its flags, and hands it to
:func:`shared.service.serve`; the per-service ``__main__`` modules only name the part.
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
from pathlib import Path

from services.registry import CONTROLLERS, ESTIMATORS, SENSORS, TASKS
from shared.bus import StopFlag
from shared.config import ConfigError, add_config_flags, config_from_flags
from shared.geometry import Pose2D
from shared.provenance import made_with
from shared.results import point_latest, run_folder, write_bytes_atomic, write_json_atomic
from shared.roles.controller import ControllerNode
from shared.roles.evaluator import EvaluatorNode
from shared.roles.plugin import ControllerError
from shared.roles.sensor import SensorNode
from shared.seeding import stream
from shared.service import add_world_args, run_service, serve, service_parser
from shared.world import World
from shared.world_loader import load_world

log = logging.getLogger("zencomp.mains")


def sensor_main(name: str, doc: str, argv: list[str] | None = None) -> int:
    """``python -m services.<sensor>``: the sensor's config as flags, served on the bus."""
    kind = SENSORS.get(name)
    parser = service_parser(f"python -m services.{name}", doc)
    add_world_args(parser, "seed for the sensor's noise")
    add_config_flags(parser, kind.config)
    args = parser.parse_args(argv)

    def body(stop: StopFlag) -> None:
        node = SensorNode(kind.make(load_world(args.world), args.seed,
                                    config_from_flags(args, kind.config)), live=True)
        try:
            serve(node, args, stop)
        finally:
            node.close()

    return run_service(args.log_level, body)


def controller_main(doc: str, argv: list[str] | None = None) -> int:
    """``python -m services.controller``: a built-in controller or a plug-in file, live."""
    env = os.environ
    parser = service_parser("python -m services.controller", doc)
    task = env.get("ZENCOMP_TASK") or "coverage"
    default = (TASKS.get(task).controller if task in TASKS.names() else CONTROLLERS.names()[0])
    parser.add_argument("--behaviour", choices=CONTROLLERS.names(),
                        default=env.get("ZENCOMP_BEHAVIOUR") or default,
                        help="which controller (env ZENCOMP_BEHAVIOUR; default: the one of "
                             "the task in ZENCOMP_TASK, %(default)s)")
    parser.add_argument("--preset", default=env.get("ZENCOMP_PRESET") or None,
                        help="its parameter preset (env ZENCOMP_PRESET; default: the "
                             "controller's own)")
    parser.add_argument("--controller", default=env.get("ZENCOMP_CONTROLLER") or "",
                        help="instead of --behaviour: FILE.py:ClassName of a plug-in (or "
                             "NAME[:PRESET]; env ZENCOMP_CONTROLLER)")
    parser.add_argument("--controller-config", default="",
                        help="TOML file of the plug-in's settings")
    add_world_args(parser, "seed for its random choices")
    args = parser.parse_args(argv)

    def body(stop: StopFlag) -> None:
        from services.plugins import make_controller, parse_ref
        text = args.controller or (f"{args.behaviour}:{args.preset}" if args.preset
                                   else args.behaviour)
        ref = parse_ref(text)
        world = load_world(args.world)

        def fresh():
            """The controller as built at start: again after each sim restart."""
            return make_controller(ref, args.controller_config, stream(args.seed, "controller"),
                                   world)

        try:
            node = ControllerNode(fresh(), restart=fresh)
        except ControllerError as exc:
            log.error("%s\n%s", exc, exc.details)
            raise SystemExit(1) from exc
        log.info("controller %s, seed %d", ref.label, args.seed)
        try:
            serve(node, args, stop, passes=(ControllerError,))
        except ControllerError as exc:  # the controller's own fault: say so, then stop
            log.error("%s; the controller stops (the base brakes on its timeout)\n%s", exc,
                      exc.details)
            raise SystemExit(1) from exc
        finally:
            node.close()

    return run_service(args.log_level, body)


def initial_pose(world: World, spec: str) -> Pose2D | None:
    """``start`` (the world's start pose), ``unknown`` (None: search) or ``x,y,yaw``."""
    if spec == "start":
        return world.start.pose
    if spec == "unknown":
        return None
    try:
        return Pose2D.from_xyt(tuple(float(v) for v in spec.split(",")))
    except ValueError as exc:
        raise ConfigError(f"--initial {spec!r}: use start, unknown or x,y,yaw") from exc


def estimator_main(name: str, doc: str, argv: list[str] | None = None) -> int:
    """``python -m services.<estimator>``: a registered estimator with a preset, live."""
    env = os.environ
    kind = ESTIMATORS.get(name)
    parser = service_parser(f"python -m services.{name}", doc)
    add_world_args(parser, "seed for its random sampling")
    parser.add_argument("--preset", default=env.get("ZENCOMP_ESTIMATOR_PRESET",
                                                    kind.default_preset),
                        help=f"parameter preset: {', '.join(kind.presets)} "
                             "(env ZENCOMP_ESTIMATOR_PRESET; default %(default)s)")
    parser.add_argument("--initial", default=env.get("ZENCOMP_INITIAL", "start"),
                        help="initial estimate: start (the world's start pose), unknown "
                             "(search) or x,y,yaw (env ZENCOMP_INITIAL; default %(default)s)")
    args = parser.parse_args(argv)

    def body(stop: StopFlag) -> None:
        world = load_world(args.world)
        node = kind.live(world, args.preset, stream(args.seed, name),
                         initial_pose(world, args.initial))
        log.info("%s: preset %s, initial %s", name, args.preset, args.initial)
        serve(node, args, stop)

    return run_service(args.log_level, body)


def evaluator_main(doc: str, argv: list[str] | None = None) -> int:
    """``python -m services.evaluator --task T``: the evaluator of task T, live, under the
    task's service name.

    Writes the result and artefacts when the trial ends or the service is stopped.
    """
    env = os.environ
    parser = service_parser("python -m services.evaluator", doc)
    parser.add_argument("--task", choices=TASKS.names(), default=env.get("ZENCOMP_TASK",
                                                                         "coverage"),
                        help="which task's trial (env ZENCOMP_TASK; default %(default)s)")
    chosen = parser.parse_known_args(argv)[0].task
    if chosen not in TASKS.names():  # from ZENCOMP_TASK, which argparse does not check
        parser.error(f"ZENCOMP_TASK {chosen!r}: use one of {', '.join(TASKS.names())}")
    task = TASKS.get(chosen)
    service = task.service
    add_world_args(parser, "unused; accepted for a uniform command line")
    parser.add_argument("--duration", type=float,
                        default=env.get("ZENCOMP_DURATION", str(task.duration_s)),
                        help="trial length in sim seconds (env ZENCOMP_DURATION; default "
                             "%(default)s)")
    parser.add_argument("--out", default=env.get("ZENCOMP_RESULTS", "results/live"),
                        help="folder under which each trial gets a folder of its own, "
                             "<UTC time>-<sim run>, and latest names the newest "
                             "(env ZENCOMP_RESULTS)")
    parser.add_argument("--name", default=service, help="file name of the result")
    args = parser.parse_args(argv)

    def body(stop: StopFlag) -> None:
        world = load_world(args.world)
        closed = []

        def close_invalid(evaluator, first_pose, reason: str) -> None:
            """A trial cut by a sim restart: written as invalid, never as a result."""
            closed.append(reason)
            log.warning("trial %d is invalid: %s; a new trial begins", len(closed), reason)
            if first_pose is not None:
                save(args, first_pose.run, {
                    "world": args.world, "robot": args.robot, "complete": False,
                    "start": [first_pose.x, first_pose.y, first_pose.yaw],
                    **evaluator.result(), "valid": False, "invalid_reason": reason},
                    evaluator.artefacts(f"{args.world} (invalid)"))

        node = EvaluatorNode(task.evaluator(world, args.duration), service,
                             restart=lambda: task.evaluator(world, args.duration),
                             on_closed=close_invalid)
        wall0 = time.monotonic()
        report = serve(node, args, stop)
        if node.first_pose is None:
            log.info("no trial ran: no pose arrived")
            return
        p, evaluator = node.first_pose, node.evaluator
        save(args, p.run, {"world": args.world, "robot": args.robot, "complete": evaluator.done,
                           "start": [p.x, p.y, p.yaw], **evaluator.result(),
                           "inputs_dropped": report.dropped, "invalid_before": len(closed),
                           "foreign_poses": node.foreign, "run_clashes": node.watch.clashes,
                           "wall_s": round(time.monotonic() - wall0, 3)},
             evaluator.artefacts(args.world))

    return run_service(args.log_level, body)


def save(args: argparse.Namespace, run: str, result: dict, artefacts: dict[str, bytes]) -> None:
    """One trial's JSON result and artefacts in a folder of its own (each file written
    atomically), then ``latest`` pointed at it: no earlier result is ever replaced.

    A results folder that cannot be written is said once, and the result goes to a
    fallback folder this user owns instead; if that fails too, the service exits as on
    bad settings (exit 2), which ``zencomp up`` does not restart: a rerun would fail the
    same way.
    """
    result = {**result, "made_with": made_with()}
    try:
        folder = _save_under(Path(args.out), run, args.name, result, artefacts)
    except OSError as exc:
        fallback = Path(tempfile.gettempdir()) / f"zencomp-results-{os.getuid()}"
        log.error("cannot write the result under %s (%s); writing it under %s instead",
                  args.out, exc.strerror or exc, fallback)
        try:
            folder = _save_under(fallback, run, args.name, result, artefacts)
        except OSError as again:  # said as bad settings: exit 2, never restarted
            raise ConfigError(f"cannot write the result under {fallback} either "
                              f"({again.strerror or again}): it is lost; give --out "
                              "(ZENCOMP_RESULTS) a folder this user can write") from None
    scalars = [f"{k} {v}" for k, v in result.items()
               if isinstance(v, bool | float) and k not in ("wall_s", "complete")]
    log.info("result -> %s: %s", folder / f"{args.name}.json", ", ".join(scalars[:6]))


def _save_under(parent: Path, run: str, name: str, result: dict,
                artefacts: dict[str, bytes]) -> Path:
    folder = run_folder(parent, run, time.time())
    for suffix, data in artefacts.items():
        write_bytes_atomic(folder / f"{name}{suffix}", data)
    write_json_atomic(folder / f"{name}.json", result)
    point_latest(parent, folder)
    return folder
