"""One stack description: ``zencomp up`` and ``compose.yaml`` run the same services."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from services.core.registry import ESTIMATORS, SENSORS, TASKS
from services.up.launcher import UpConfig
from services.up.stack import BY_NAME, COMMON, STACK, task_services
from shared.config import ConfigError

ROOT = Path(__file__).resolve().parent.parent
COMPOSE = yaml.safe_load((ROOT / "compose.yaml").read_text())["services"]
CAMPAIGN_ONLY = {"scheduler", "worker"}  # the cluster profile: campaigns, not the robot stack
START_STEPS = {"results", "bus"}  # one-shot: the results folder made writable, the logins
BUS = {"stack-bus"}  # the secured stack's own router, behind the public one


def test_compose_runs_every_service_of_the_stack_and_nothing_else() -> None:
    assert set(COMPOSE) - CAMPAIGN_ONLY - START_STEPS - BUS == set(BY_NAME)


def test_compose_runs_the_secured_stack_zencomp_up_runs_each_service_as_its_role() -> None:
    """The same two routers as ``zencomp up``, on the bus volume's sockets; every service
    logs in with its role's file there (tests/test_docker.py runs it)."""
    from services.up.bus_volume import compose_access
    from shared.access import ROLES, SERVICE_ROLES

    folder = Path("/run/zencomp")
    access = compose_access(folder)
    for name, args in access.routers():
        assert COMPOSE[name]["command"] == ["python", "-m", "services.router", *args], name
        assert "bus:/run/zencomp" in COMPOSE[name]["volumes"]
    assert COMPOSE["bus"]["command"][3] == str(folder)
    assert COMPOSE["bus"]["command"][4] == "${ZENCOMP_ZENOH_PROFILE:-secured}"
    for service in STACK:
        if service.name == "router":
            continue
        entry = COMPOSE[service.name]
        role = SERVICE_ROLES[service.module]
        assert role in ROLES
        assert entry["environment"]["ZENOH_CONFIG"] == str(access.role_file(role)), service.name
        assert entry["environment"]["ZENOH_CONNECT"] == ""  # the role's file names the socket
        assert "bus:/run/zencomp:ro" in entry["volumes"], service.name
        assert "stack-bus" in entry["depends_on"], service.name


@pytest.mark.parametrize("service", STACK, ids=lambda s: s.name)
def test_each_compose_service_is_the_stack_s(service) -> None:
    entry = COMPOSE[service.name]
    assert tuple(entry["command"][:3]) == service.command()
    assert entry.get("profiles", []) == ([service.profile] if service.profile else [])
    env = entry["environment"]
    for setting in (*(COMMON if service.name != "router" else ()), *service.settings):
        if setting.env:
            assert setting.env in env, f"{service.name}: compose does not set {setting.env}"
    assert env["ZENCOMP_SERVICE"] == service.name


def test_every_sensor_and_estimator_of_a_task_is_a_stack_service() -> None:
    for name in TASKS.names():
        task = TASKS.get(name)
        assert set(task.sensors) | set(task.estimators) <= set(BY_NAME), name
    assert set(SENSORS.names()) | set(ESTIMATORS.names()) <= set(BY_NAME)


@pytest.mark.parametrize("task", TASKS.names())
def test_zencomp_up_starts_what_the_stack_says_for_each_task(task) -> None:
    config = UpConfig(task=task, behaviour=TASKS.get(task).controller)
    started = [(spec.name, spec.module) for spec in config.services()]
    expected = [(name, service.module) for service, name in task_services(
        task, autonomous=True, localiser=False, viewer=True, record=False)]
    # secured by default: the public router, then the stack's own behind it
    assert started == [expected[0], ("stack-bus", "router"), *expected[1:]]
    opened = UpConfig(task=task, behaviour=TASKS.get(task).controller, open_bus=True)
    assert [(spec.name, spec.module) for spec in opened.services()] == expected
    evaluator = dict(started)[TASKS.get(task).service]
    assert evaluator == "evaluator"
    spec = next(s for s in config.services() if s.module == "evaluator")
    assert f"--task={task}" in spec.args
    # what a compose profile adds for this task's sensors is named in the compose header
    for sensor in TASKS.get(task).sensors:
        if BY_NAME[sensor].profile:
            assert f"--profile {BY_NAME[sensor].profile}" in (ROOT / "compose.yaml").read_text()


def test_every_service_reads_the_environment_compose_sets() -> None:
    """A setting with an environment variable is read by its service: the name is in its
    module's source (or in the service mains it uses)."""
    mains = (ROOT / "services" / "core" / "mains.py").read_text() + \
        (ROOT / "shared" / "bus" / "service.py").read_text()
    for service in STACK:
        folder = ROOT / "services" / service.module
        text = "".join(p.read_text() for p in folder.rglob("*.py")) + mains
        for setting in service.settings:
            if setting.env:
                assert setting.env in text, f"{service.name} never reads {setting.env}"


def test_without_its_router_up_starts_the_rest_against_the_given_one() -> None:
    config = UpConfig(router=False, listen="tcp/127.0.0.1:7999")
    names = [spec.name for spec in config.services()]
    assert "router" not in names and names[0] == "sim"
    assert all("tcp/127.0.0.1:7999" in spec.args for spec in config.services())


@pytest.mark.parametrize(("flags", "controller", "evaluator"), [
    ([], "sweep", "coverage"),
    (["--task", "doors", "--world", "two_rooms"], "doors", "crossing"),
    (["--behaviour", "doors", "--world", "two_rooms"], "doors", "crossing"),
    (["--task", "localise-closed"], "waypoints", "accuracy"),
])
def test_up_runs_the_task_s_controller_unless_told_otherwise(flags, controller,
                                                             evaluator) -> None:
    from services.cli.main import parser
    from services.up.command import config_from_args
    specs = {s.name: s for s in config_from_args(parser().parse_args(["up", *flags]))
             .services()}
    assert f"--behaviour={controller}" in specs["controller"].args
    assert specs[evaluator].module == "evaluator"


def test_up_with_ros2_adds_the_bridge_on_its_domain_and_namespace() -> None:
    from services.cli.main import parser
    from services.up.command import config_from_args
    plain = config_from_args(parser().parse_args(["up"])).services()
    assert "ros2" not in {s.name for s in plain}
    specs = {s.name: s for s in config_from_args(parser().parse_args(
        ["up", "--ros2", "--ros-domain", "7", "--ros-namespace", "/robot1"])).services()}
    assert specs["ros2"].module == "ros2"
    assert {"--domain=7", "--namespace=/robot1", "--robot=r0"} <= set(specs["ros2"].args)


def test_on_the_secured_stack_each_service_logs_in_as_its_role_on_the_stack_s_router() -> None:
    from services.up.access import StackAccess
    from shared.access import ROLES, SERVICE_ROLES

    config = UpConfig(task="doors", behaviour="doors", localiser=True, record="/tmp/x.mcap",
                      ros2=True)
    access = config.access
    assert isinstance(access, StackAccess) and config.listen == access.public
    specs = {spec.name: spec for spec in config.services()}
    assert f"--listen={config.listen}" in specs["router"].args
    assert f"--connect={access.relay_endpoint}" in specs["stack-bus"].args
    for name, spec in specs.items():
        if spec.module == "router":
            continue
        role = SERVICE_ROLES[spec.module]
        assert role in ROLES and spec.args[spec.args.index("--connect") + 1] == \
            access.stack_endpoint, name
        assert spec.args[spec.args.index("--zenoh-config") + 1] == str(access.role_file(role))
    assert {SERVICE_ROLES[s.module] for s in specs.values() if s.module != "router"} == {
        "sim", "sensor", "localiser", "controller", "evaluator", "viewer", "record", "ros2"}
    # --open and --no-router (someone else's router) run without logins
    assert UpConfig(open_bus=True).access is None and UpConfig(router=False).access is None


def test_a_secured_stack_s_folder_is_this_user_s_alone_and_a_killed_one_s_goes(tmp_path) -> None:
    import socket
    import stat

    from services.up.access import StackAccess

    root = tmp_path / "z"
    root.mkdir(mode=0o700)  # a folder others may enter is refused (see below)
    killed = root / "r0-1"
    killed.mkdir()
    (killed / "sim.json5").write_text("{}")  # a stack killed before it could clean up
    live = root / "r0-2"
    live.mkdir()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as server:
        server.bind(str(live / "stack.sock"))  # a stack still running: a router listens
        server.listen()
        StackAccess(root / "r0-3", "tcp/127.0.0.1:7447").prepare()
    assert not killed.exists() and (live / "stack.sock").exists()
    made = root / "r0-3"
    assert stat.S_IMODE(made.stat().st_mode) == 0o700
    files = sorted(p.name for p in made.iterdir())
    assert "credentials.txt" in files and "sim.json5" in files and "public-router.json5" in files
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in made.iterdir())
    passwords = dict(line.split(":") for line in (made / "credentials.txt").read_text().split())
    assert len(set(passwords.values())) == len(passwords) and all(
        len(p) >= 24 for p in passwords.values())
    root.chmod(0o755)
    with pytest.raises(ConfigError, match="not this user's alone"):
        StackAccess(root / "r0-4", "tcp/127.0.0.1:7447").prepare()
