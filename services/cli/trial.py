"""``zencomp trial``, ``zencomp campaign`` and ``zencomp worker``: arguments and running."""

from __future__ import annotations

import argparse
import json
import logging
import os
import shlex
import sys
from pathlib import Path

from services.core.registry import CONTROLLERS, ESTIMATORS, TASKS
from services.trials.engine import DEFAULT_ENGINE, ENGINES
from shared.bus import add_zenoh_args, open_session, options_from_args
from shared.config import DefaultsHelpFormatter
from shared.roles.plugin import ControllerError
from shared.schedule import TRIAL_DURATION_S
from shared.world_gen import expand_names
from shared.world_loader import DEFAULT_WORLD


def add_parsers(sub: argparse._SubParsersAction) -> None:
    env = os.environ
    trial = sub.add_parser("trial", help="run one deterministic lock-step trial",
                           formatter_class=DefaultsHelpFormatter)
    trial.add_argument("--task", choices=TASKS.names(), default="coverage")
    trial.add_argument("--world", default=os.environ.get("ZENCOMP_WORLD", DEFAULT_WORLD))
    trial.add_argument("--seed", type=int, default=0)
    trial.add_argument("--preset", default=None,
                       help="the controller's parameter preset (default: its own)")
    trial.add_argument("--duration", type=float, default=None,
                       help=f"sim seconds (default: the task's, {TRIAL_DURATION_S:g})")
    trial.add_argument("--controller", default="",
                       help="who drives: NAME[:PRESET] of a built-in, or FILE.py:ClassName "
                            "(default: the task's own)")
    trial.add_argument("--controller-config", default="",
                       help="TOML file of the plug-in's settings (given to it as a dict)")
    trial.add_argument("--out", default=None, help="folder for the JSON result and PNG map")
    trial.add_argument("--engine", choices=ENGINES, default=DEFAULT_ENGINE,
                       help="physics step and LiDAR ray caster (reference: 240 Hz, PyBullet rays)")
    add_sync_args(trial)
    trial.add_argument("--publish", action="store_true",
                       help="mirror the trial onto Zenoh under trials/<campaign>/<trial>/...")
    trial.add_argument("--campaign", default="adhoc", help="campaign name used by --publish")
    trial.add_argument("--record", default="", metavar="FILE.mcap",
                       help="record every message of the trial (log time = sim time)")
    trial.add_argument("--foxglove", action="store_true",
                       help="with --record: also write Foxglove's schemas")
    add_zenoh_args(trial)

    camp = sub.add_parser("campaign", help="run many randomized trials on worker processes",
                          formatter_class=DefaultsHelpFormatter)
    camp.add_argument("--task", choices=TASKS.names(), default="coverage")
    camp.add_argument("--worlds", default=env.get("ZENCOMP_WORLDS_LIST", "simple,box1,box2"),
                      help="comma-separated worlds: names, files, generated ones (gen:42) "
                           "and ranges of them (gen:1-50, gen-doors:1-20)")
    camp.add_argument("--presets", "--preset", default=None,
                      help="comma-separated presets, e.g. paper,final (default: the "
                           "controller's own)")
    camp.add_argument("--controllers", "--controller", default="",
                      help="comma-separated controllers to score on the same seeds: "
                           "NAME[:PRESET] or FILE.py:ClassName (default: the task's own "
                           "with --presets)")
    camp.add_argument("--controller-config", default="",
                      help="TOML file of the plug-ins' settings")
    camp.add_argument("--trials", type=int, default=10, help="trials per world and preset")
    add_sync_args(camp)
    camp.add_argument("--seed", type=int, default=1, help="campaign seed")
    camp.add_argument("--duration", type=float, default=None,
                      help=f"sim seconds per trial (default: the task's, {TRIAL_DURATION_S:g})")
    camp.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    camp.add_argument("--engine", choices=ENGINES, default=DEFAULT_ENGINE,
                      help="physics step and LiDAR ray caster (reference: 240 Hz, PyBullet rays)")
    camp.add_argument("--out", default=env.get("ZENCOMP_RESULTS", "results/campaign"))
    camp.add_argument("--cluster", default=env.get("ZENCOMP_CLUSTER", ""),
                      metavar="tcp://HOST:8786",
                      help="run the trials on this Dask scheduler instead of local workers "
                           "(env ZENCOMP_CLUSTER; needs the cluster extra)")
    camp.add_argument("--publish", action="store_true",
                      help="mirror progress and results onto Zenoh under trials/<name>/")
    camp.add_argument("--name", default=env.get("ZENCOMP_CAMPAIGN", "default"),
                      help="campaign name in the mirrored keys (env ZENCOMP_CAMPAIGN)")
    add_zenoh_args(camp)

    worker = sub.add_parser("worker", help="start Dask worker processes for campaigns",
                            formatter_class=DefaultsHelpFormatter)
    worker.add_argument("scheduler", nargs="?", default=env.get("ZENCOMP_CLUSTER", ""),
                        metavar="tcp://HOST:8786", help="the Dask scheduler (env ZENCOMP_CLUSTER)")
    worker.add_argument("--processes", type=int, default=os.cpu_count() or 1,
                        help="worker processes (one trial at a time each)")
    trial.set_defaults(run=run_trial_command)
    camp.set_defaults(run=run_campaign_command)
    worker.set_defaults(run=run_worker_command)


def add_sync_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sync", action="store_true",
                        help="take each period's command over Zenoh from an external "
                             "controller (docs/sync-trials.md); trials run one at a time")
    parser.add_argument("--sync-timeout-s", type=float, default=5.0,
                        help="wall seconds to wait for each answer before the trial fails")
    parser.add_argument("--sync-startup-s", type=float, default=30.0,
                        help="wall seconds to wait for the controller to appear")
    parser.add_argument("--robot", default=os.environ.get("ZENCOMP_ROBOT", "r0"),
                        help="robot id of the keys a sync trial uses")


def _config_path(path: str) -> str:
    return str(Path(path).resolve()) if path else ""


def controller_field(text: str, task_name: str) -> tuple[str, str]:
    """(TrialSpec.controller, preset) for a reference: the task's own controller with a
    preset stays in the preset field, so its trials keep their ids and results."""
    from services.core.plugins import parse_ref
    ref = parse_ref(text)
    task = TASKS.get(task_name)
    if not ref.is_plugin and ref.name == task.controller and task.preset_of == "controller":
        return "", ref.preset
    return (ref.spec if ref.is_plugin else f"{ref.name}:{ref.preset}"), ""


def _split(text: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in text.split(",") if v.strip())


def _defaults(args: argparse.Namespace) -> tuple[str, float]:
    """The default preset (of the task's controller, or of the estimator it names in
    ``preset_of``) and the task's trial length."""
    task = TASKS.get(args.task)
    kind = (CONTROLLERS.get(task.controller) if task.preset_of == "controller"
            else ESTIMATORS.get(task.preset_of))
    return kind.default_preset, task.duration_s


def run_trial_command(args: argparse.Namespace) -> int:
    from services.trials.lockstep import trial_parts
    from services.trials.spec import TrialSpec
    from shared.results import write_json_atomic
    preset, duration_s = _defaults(args)
    controller = controller_field(args.controller, args.task) if args.controller else ("", "")
    spec = TrialSpec(world=args.world, seed=args.seed, preset=controller[1] or args.preset
                     or preset, duration_s=args.duration or duration_s, task=args.task,
                     controller=controller[0],
                     controller_config=_config_path(args.controller_config),
                     engine=args.engine)
    trial_parts(spec)  # a bad preset fails here, before any session opens
    out = Path(args.out) if args.out else None
    if args.sync:
        from dataclasses import replace

        from services.trials.sync import run_sync_trial
        from shared.bus import Bus
        spec = replace(spec, controller="bus", controller_config="")
        with open_session(options_from_args(args)) as session:
            try:
                result = run_sync_trial(spec, Bus(session, args.robot), args.sync_timeout_s,
                                        args.sync_startup_s, out)
            except ControllerError as exc:
                print(f"zencomp trial: {exc}", file=sys.stderr)
                return 1
    else:
        result = _run_with_sinks(args, spec, out)
    if out is not None:
        write_json_atomic(out / f"{spec.trial_id}.json", result)
    printed = {k: v for k, v in result.items() if k != "timeline"}
    print(json.dumps(printed, indent=2))
    return 1 if result.get("failed") else 0


def _run_with_sinks(args: argparse.Namespace, spec, out: Path | None) -> dict:
    """A lock-step trial, mirrored onto Zenoh (--publish) and recorded (--record) if asked."""
    from contextlib import ExitStack

    from services.trials.lockstep import run_trial
    with ExitStack() as stack:
        sinks = []
        if args.record:
            from services.record.commands import foxglove_view
            from services.record.mcapfile import Recorder, TrialRecording
            recorder = stack.enter_context(Recorder(Path(args.record), {
                "world": spec.world, "seed": str(spec.seed), "trial_id": spec.trial_id,
                "command": shlex.join(["zencomp", *sys.argv[1:]])},
                foxglove=foxglove_view(spec.world) if args.foxglove else None))
            sinks.append(TrialRecording(recorder))
        if args.publish:
            from services.trials.mirror import TrialMirror
            session = stack.enter_context(open_session(options_from_args(args)))
            sinks.append(TrialMirror(session, args.campaign, spec.trial_id))
        return run_trial(spec, out, sinks)


def run_campaign_command(args: argparse.Namespace) -> int:
    from services.trials.campaign import kept_trials, run_campaign
    from services.trials.lockstep import trial_parts
    from services.trials.spec import CampaignSpec
    from shared.world_loader import load_world
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    preset, duration_s = _defaults(args)
    controllers = tuple(controller_field(c, args.task) for c in _split(args.controllers))
    spec = CampaignSpec(worlds=expand_names(_split(args.worlds)),
                        presets=_split(args.presets or preset),
                        trials=args.trials, seed=args.seed,
                        duration_s=args.duration or duration_s, task=args.task,
                        controllers=controllers,
                        controller_config=_config_path(args.controller_config),
                        engine=args.engine)
    for world in spec.worlds:  # fail before any worker starts
        load_world(world)
    for trial in spec.trial_specs()[:: spec.trials]:  # one per world and preset
        trial_parts(trial)
    out = Path(args.out)
    try:
        if args.sync:
            return _run_sync_campaign(args, spec, out)
        if args.publish:
            from services.trials.mirror import CampaignMirror
            with open_session(options_from_args(args)) as session:
                mirror = CampaignMirror(session, args.name, len(spec.trial_specs()))
                results = run_campaign(spec, out, workers=args.workers, cluster=args.cluster,
                                       on_result=mirror)
        else:
            results = run_campaign(spec, out, workers=args.workers, cluster=args.cluster)
    except KeyboardInterrupt:
        kept = kept_trials(spec, out) if (out / "trials.jsonl").exists() else 0
        print(f"\ninterrupted: {kept} of {len(spec.trial_specs())} trials are kept in "
              f"{out / 'trials.jsonl'}; run the same command again to resume", file=sys.stderr)
        return 130
    if (out / "summary.md").exists():
        print((out / "summary.md").read_text())
    print(f"{len(results)} trials in {out / 'trials.jsonl'}")
    return 0


def _run_sync_campaign(args: argparse.Namespace, spec, out: Path) -> int:
    """Every trial in turn, each driven over Zenoh by the one external controller."""
    from dataclasses import replace

    from services.trials.campaign import run_campaign
    from services.trials.sync import run_sync_trial
    from shared.bus import Bus
    spec = replace(spec, controllers=(("bus", ""),), controller_config="")
    with open_session(options_from_args(args)) as session:
        bus = Bus(session, args.robot)
        try:
            results = run_campaign(spec, out, run_one=lambda s: run_sync_trial(
                s, bus, args.sync_timeout_s, args.sync_startup_s, out))
        except ControllerError as exc:
            print(f"zencomp campaign: {exc}", file=sys.stderr)
            return 1
    print((out / "scoreboard.md").read_text())
    print(f"{len(results)} trials in {out / 'trials.jsonl'}")
    return 0


def run_worker_command(args: argparse.Namespace) -> int:
    """``dask worker`` with the settings trials need: one thread per process (a trial
    owns its physics client), processes spawned, not forked."""
    if not args.scheduler:
        print("zencomp worker: name the scheduler (tcp://HOST:8786) or set ZENCOMP_CLUSTER",
              file=sys.stderr)
        return 2
    try:
        import distributed  # noqa: F401
    except ImportError:
        print("zencomp worker: needs Dask: pip install -e '.[cluster]'", file=sys.stderr)
        return 2
    cmd = [sys.executable, "-m", "distributed.cli.dask_worker", args.scheduler,
           "--nthreads", "1", "--nworkers", str(max(1, args.processes))]
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD": "spawn"}
    os.execvpe(cmd[0], cmd, env)
    return 0  # not reached
