"""The live evaluator: one task's trial scored from the bus, written when it ends.

The trial belongs to the sim run it began in. Its messages are checkpointed as they are
fed (:mod:`services.evaluator.journal`), so an evaluator killed, paused or restarted
mid-trial takes the same trial up again and says so (``resumed``), or, if that run is
gone, writes the trial as invalid; it never scores a new trial from mid-run as if it
had begun there. A sim restart mid-trial closes the trial as invalid too.
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from services.core.registry import TASKS
from services.evaluator.journal import TrialJournal, journal_path, read_checkpoint
from services.evaluator.latest import LatestClaim
from shared.bus import StopFlag, options_from_args
from shared.bus.service import add_world_args, run_service, serve, service_parser
from shared.config import ConfigError
from shared.floor_plan import with_caption
from shared.provenance import made_with
from shared.results import (
    encode_png,
    point_latest,
    run_folder,
    stack_key,
    write_bytes_atomic,
    write_json_atomic,
)
from shared.roles.evaluator import EvaluatorNode
from shared.world_loader import load_world

log = logging.getLogger("zencomp.evaluator")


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
    add_world_args(parser, "unused; accepted for a uniform command line")
    parser.add_argument("--duration", type=float,
                        default=env.get("ZENCOMP_DURATION", str(task.duration_s)),
                        help="trial length in sim seconds (env ZENCOMP_DURATION; default "
                             "%(default)s)")
    parser.add_argument("--out", default=env.get("ZENCOMP_RESULTS", "results/live"),
                        help="folder under which each trial gets a folder of its own, "
                             "<UTC time>-<sim run>; latest-<robot>-<port> names this "
                             "stack's newest, latest any stack's (env ZENCOMP_RESULTS)")
    parser.add_argument("--name", default=task.service, help="file name of the result")
    args = parser.parse_args(argv)
    return run_service(args.log_level, lambda stop: run(args, task, stop))


def run(args: argparse.Namespace, task, stop: StopFlag) -> None:
    world = load_world(args.world)
    stack = stack_key(args.robot, (options_from_args(args).connect or ("",))[0])
    journal = TrialJournal(journal_path(Path(args.out), args.name, stack))
    claim = LatestClaim(Path(args.out), stack)
    closed = []

    def fed(topic, msg) -> None:
        claim.begin()
        journal.append(topic, msg)

    def close_invalid(cut: EvaluatorNode, reason: str) -> None:
        """A trial cut short (a sim restart, a lost run): written as invalid."""
        closed.append(reason)
        log.warning("trial %d is invalid: %s; a new trial begins", len(closed), reason)
        journal.end()
        first = cut.first_pose
        if first is not None:
            save(args, first.run, {
                "world": args.world, "robot": args.robot, "complete": False,
                "start": [first.x, first.y, first.yaw], **cut.result(), "valid": False,
                "invalid_reason": reason}, cut.evaluator.artefacts(f"{args.world} (invalid)"),
                 claim)

    node = EvaluatorNode(task.evaluator(world, args.duration), task.service,
                         restart=lambda: task.evaluator(world, args.duration),
                         on_closed=close_invalid, on_fed=fed,
                         on_decided=journal.restart_with)
    checkpoint = read_checkpoint(journal.path, node.inputs)
    if checkpoint is not None:
        log.info("a checkpoint of %d messages of run %s: resuming if that run goes on",
                 len(checkpoint.fed), checkpoint.run)
        node.take_up(checkpoint)
    wall0 = time.monotonic()
    try:
        report = serve(node, args, stop)
    finally:
        journal.close()
    if node.first_pose is None:
        log.info("no trial ran: no pose arrived")
        return
    p, evaluator = node.first_pose, node.evaluator
    save(args, p.run, {"world": args.world, "robot": args.robot, "complete": evaluator.done,
                       "start": [p.x, p.y, p.yaw], **node.result(),
                       "inputs_dropped": report.dropped, "invalid_before": len(closed),
                       "foreign_poses": node.foreign, "run_clashes": node.watch.clashes,
                       "wall_s": round(time.monotonic() - wall0, 3)},
         evaluator.artefacts(args.world), claim)
    if evaluator.done:
        journal.end()
    else:  # stopped: a restart on the same run resumes it without writing it again
        journal.mark_written()
        journal.close()


def save(args: argparse.Namespace, run: str, result: dict, artefacts: dict[str, bytes],
         claim: LatestClaim | None = None) -> None:
    """One trial's JSON result and artefacts in a folder of its own (each file written
    atomically), then ``latest`` pointed at it: no earlier result is ever replaced. With
    a ``claim``, ``latest-<stack>`` is pointed too, and ``latest`` only if no other
    stack's running trial holds it (:mod:`services.evaluator.latest`).

    A results folder that cannot be written is said once, and the result goes to a
    fallback folder this user owns instead; if that fails too, the service exits as on
    bad settings (exit 2), which ``zencomp up`` does not restart: a rerun would fail the
    same way.
    """
    result = {**result, "made_with": made_with()}
    if result.get("complete") is False:
        artefacts = label_partial(artefacts, result, args.duration)
    links = ["latest"] if claim is None or claim.may_point() else []
    if claim is not None:
        links.append(f"latest-{claim.stack}")
        claim.end()
    try:
        folder = _save_under(Path(args.out), run, args.name, result, artefacts, links)
    except OSError as exc:
        fallback = Path(tempfile.gettempdir()) / f"zencomp-results-{os.getuid()}"
        log.error("cannot write the result under %s (%s); writing it under %s instead",
                  args.out, exc.strerror or exc, fallback)
        try:
            folder = _save_under(fallback, run, args.name, result, artefacts, links)
        except OSError as again:  # said as bad settings: exit 2, never restarted
            raise ConfigError(f"cannot write the result under {fallback} either "
                              f"({again.strerror or again}): it is lost; give --out "
                              "(ZENCOMP_RESULTS) a folder this user can write") from None
    scalars = [f"{k} {v}" for k, v in result.items()
               if isinstance(v, bool | float) and k not in ("wall_s", "complete")]
    log.info("result -> %s: %s", folder / f"{args.name}.json", ", ".join(scalars[:6]))


def label_partial(artefacts: dict[str, bytes], result: dict,
                  duration_s: float) -> dict[str, bytes]:
    """The PNG of a trial that stopped before its end, captioned so: "partial: stopped at
    42.3 s of 180 s" in an amber band below the picture."""
    if ".png" not in artefacts:
        return artefacts
    img = cv2.imdecode(np.frombuffer(artefacts[".png"], np.uint8), cv2.IMREAD_COLOR)
    if img is None:  # not a picture this service can read: written as it came
        log.warning("the partial result's PNG does not decode; it is written unlabelled")
        return artefacts
    caption = (f"partial: stopped at {result.get('sim_duration_s', 0.0):.1f} s "
               f"of {duration_s:g} s")
    if result.get("valid") is False:
        caption += " (invalid)"
    return {**artefacts, ".png": encode_png(with_caption(img, caption))}


def _save_under(parent: Path, run: str, name: str, result: dict,
                artefacts: dict[str, bytes], links: list[str]) -> Path:
    folder = run_folder(parent, run, time.time())
    for suffix, data in artefacts.items():
        write_bytes_atomic(folder / f"{name}{suffix}", data)
    write_json_atomic(folder / f"{name}.json", result)
    for link in links:
        point_latest(parent, folder, link)
    return folder
