"""Service mains: a sensor, the controller, an estimator and a task's evaluator, live.

Each builds its part from the registry and its flags, and hands it to
:func:`shared.bus.service.serve`; the per-service ``__main__`` modules only name the part.
"""

from __future__ import annotations

import logging
import os

from services.core.registry import CONTROLLERS, ESTIMATORS, SENSORS, TASKS
from shared.bus import StopFlag
from shared.bus.service import add_world_args, run_service, serve, service_parser
from shared.config import ConfigError, add_config_flags, config_from_flags
from shared.geometry import Pose2D
from shared.roles.controller import ControllerNode
from shared.roles.plugin import ControllerError
from shared.roles.sensor import SensorNode
from shared.seeding import stream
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
        from services.core.plugins import make_controller, parse_ref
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
