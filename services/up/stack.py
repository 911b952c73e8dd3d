"""The running system, written once: every service zencomp runs and the settings each takes.

``zencomp up`` starts its children from :data:`STACK` (:mod:`services.up.launcher`), and
``tests/test_stack.py`` holds ``compose.yaml`` to it: the same services, modules,
profiles and environment variables. Which of them a trial runs follows from its task
(:class:`shared.roles.task.Task`): the task's sensors and estimators, the controller
and the task's evaluator, around the router, the simulator and the viewer.
"""

from __future__ import annotations

from dataclasses import dataclass

from services.core.registry import TASKS


@dataclass(frozen=True)
class Setting:
    """One setting a service takes: its flag, the ``zencomp up`` field that fills it, and
    the environment variable the service reads it from (compose sets that one)."""

    flag: str
    field: str
    env: str = ""  # "" when the service takes it from its command line only


@dataclass(frozen=True)
class StackService:
    """One service: its name (compose service, log prefix), module and compose profile."""

    name: str
    module: str               # python -m services.<module>
    summary: str
    profile: str = ""         # the compose profile that adds it; "" = always started
    settings: tuple[Setting, ...] = ()

    def command(self) -> tuple[str, ...]:
        return ("python", "-m", f"services.{self.module}")


# every service but the router also takes --robot, --world and --seed (ZENCOMP_ROBOT,
# ZENCOMP_WORLD, ZENCOMP_SEED) and the Zenoh connection (ZENOH_MODE, ZENOH_CONNECT)
COMMON = (Setting("--robot", "robot", "ZENCOMP_ROBOT"), Setting("--world", "world",
                                                                "ZENCOMP_WORLD"),
          Setting("--seed", "seed", "ZENCOMP_SEED"))

STACK = (
    StackService("router", "router", "the Zenoh router every service connects to",
                 settings=(Setting("--listen", "listen"),)),
    StackService("record", "record", "records robot/** into an MCAP file", profile="record",
                 settings=(Setting("--out", "record"),)),
    StackService("sim", "sim", "the PyBullet simulator: pose, odometry, contacts",
                 settings=(Setting("--speed", "speed", "ZENCOMP_SPEED"),
                           Setting("--start", "start", "ZENCOMP_START"),
                           Setting("--duration", "sim_duration_s"))),
    StackService("lidar", "lidar", "the 3D LiDAR model"),
    StackService("camera", "camera", "the panoramic camera (the two-room door task)",
                 profile="doors"),
    StackService("localiser", "localiser", "the LiDAR localiser", profile="localiser",
                 settings=(Setting("--initial", "initial", "ZENCOMP_INITIAL"),)),
    StackService("controller", "controller", "the task's controller or a plug-in",
                 settings=(Setting("--behaviour", "behaviour", "ZENCOMP_BEHAVIOUR"),
                           Setting("--preset", "preset", "ZENCOMP_PRESET"),
                           Setting("--controller", "controller", "ZENCOMP_CONTROLLER"),
                           Setting("--controller-config", "controller_config"))),
    StackService("evaluator", "evaluator", "the task's evaluator (on the bus under the "
                 "task's evaluator name: coverage, crossing or accuracy)",
                 settings=(Setting("--task", "task", "ZENCOMP_TASK"),
                           Setting("--duration", "trial_duration_s", "ZENCOMP_DURATION"),
                           Setting("--out", "results", "ZENCOMP_RESULTS"))),
    StackService("viewer", "viewer", "the web view",
                 settings=(Setting("--bind", "viewer_bind"), Setting("--port", "viewer_port"))),
    StackService("joystick", "joystick", "a Linux joystick as teleop commands",
                 profile="joystick", settings=(Setting("--device", "joystick",
                                                       "ZENCOMP_JOYSTICK"),)),
    StackService("foxglove", "foxglove", "the robot live to Foxglove or Lichtblick",
                 profile="foxglove"),
    StackService("ros2", "ros2", "the robot as a ROS 2 node on rmw_zenoh's keys",
                 profile="ros2", settings=(Setting("--domain", "ros_domain", "ROS_DOMAIN_ID"),
                                           Setting("--namespace", "ros_namespace",
                                                   "ZENCOMP_ROS_NAMESPACE"))),
)
BY_NAME = {service.name: service for service in STACK}


def task_services(task_name: str, *, autonomous: bool, localiser: bool, viewer: bool,
                  record: bool, ros2: bool = False) -> list[tuple[StackService, str]]:
    """The services a run of ``task_name`` starts, in start order, each with the name it
    runs under (the evaluator takes its task's)."""
    task = TASKS.get(task_name)
    names = ["router", *(["record"] if record else []), "sim", *task.sensors]
    names += sorted(set(task.estimators if autonomous else ()) | ({"localiser"} if localiser
                                                                   else set()))
    names += ["controller", "evaluator"] if autonomous else []
    names += ["viewer"] if viewer else []
    names += ["ros2"] if ros2 else []
    return [(BY_NAME[n], task.service if n == "evaluator" else n) for n in names]
