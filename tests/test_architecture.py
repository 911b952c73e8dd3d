"""Pure cores, thin shells: the import graph keeps Zenoh and PyBullet at the edges."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from services.registry import SENSORS

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("shared", "services")

# Modules that talk to the bus (open sessions, publish, subscribe).
BUS_MODULES = {"shared.bus", "shared.inbox", "shared.service", "services.__main__",
               "services.cli",
          "services.tools", "services.launcher", "services.trials.mirror",
          "services.trials.commands",
          "services.health", "services.mains", "services.teleop", "services.viewer.server",
          "services.trials.sync", "services.doctor", "services.record.bus",
          "services.record.commands", "services.foxglove.bridge", "services.preflight",
          "services.given_up", "services.up", "services.evaluator.live"}
# The floor plan, bottom up: shared/ (pure cores, the bus, result writers); the low
# services modules that everything may reach (registry, plug-in loading, perception,
# the PyBullet scene, the service mains and the stack description); the feature folders,
# which never import each other; the lock-step harness; the commands on top.
LOW = {"services.registry", "services.plugins", "services.perception", "services.physics_scene",
       "services.mains", "services.stack"}
FEATURES = {"camera", "controller", "coverage", "doors", "evaluator", "foxglove", "joystick",
            "lidar", "localiser", "record", "router", "sim", "viewer"}
HARNESS = "services.trials"
# what the harness may import beside the registry: the simulator it steps and the
# recording format it writes (neither is a registered part)
HARNESS_USES = {"sim", "record"}
# Modules that are the simulator, the scene builder or a sensor model and may drive PyBullet.
PHYSICS = {"services.physics_scene", "services.sim.simulator", "services.lidar.model",
           "services.camera.model"}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


def graph() -> dict[str, set[str]]:
    return {module_name(p): imports_of(p) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def touches_bus(name: str) -> bool:
    return name in BUS_MODULES or name.endswith(".__main__")


def reaches(start: str, target: str, g: dict[str, set[str]]) -> list[str] | None:
    """An import chain from ``start`` to the package or module ``target``, if any."""
    stack, seen = [(start, [start])], {start}
    while stack:
        mod, chain = stack.pop()
        for imp in g.get(mod, ()):
            if imp == target or imp.startswith(target + "."):
                return [*chain, imp]
            if imp in g and imp not in seen:
                seen.add(imp)
                stack.append((imp, [*chain, imp]))
    return None


def test_graph_sees_the_project() -> None:
    g = graph()
    assert {"shared.messages", "services.sim.simulator", "services.lidar.__main__"} <= set(g)
    assert reaches("services.sim.__main__", "zenoh", g)  # the check can find a chain


def test_no_core_module_imports_zenoh() -> None:
    g = graph()
    offenders = {m: chain for m in g if not touches_bus(m)
                 if (chain := reaches(m, "zenoh", g))}
    assert not offenders, f"core modules reaching zenoh: {offenders}"


def test_pybullet_only_in_simulator_and_sensor_models() -> None:
    g = graph()
    direct = {m for m, imps in g.items() if any(i.split(".")[0] == "pybullet" for i in imps)}
    assert direct <= PHYSICS, f"pybullet imported outside the physics modules: {direct - PHYSICS}"
    shared_offenders = {m: c for m in g if m.startswith("shared")
                        if (c := reaches(m, "pybullet", g))}
    assert not shared_offenders


def test_no_sensor_reaches_the_simulator_package() -> None:
    g = graph()
    sensor_modules = [m for m in g for s in SENSORS.names() if m.startswith(f"services.{s}")]
    assert sensor_modules
    offenders = {m: chain for m in sensor_modules if (chain := reaches(m, "services.sim", g))}
    assert not offenders, f"sensors reaching the simulator: {offenders}"


def test_submitting_a_campaign_loads_no_physics_and_no_dask() -> None:
    """The process that submits and records trials never loads PyBullet (the trials run in
    workers), and the local path does not need Dask."""
    code = ("import sys; import services.trials.campaign, services.trials.executors; "
            "print(sorted({'pybullet', 'distributed'} & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "[]"


def test_keys_and_messages_are_defined_once() -> None:
    """No module but the key table spells a key; none packs payloads by hand."""
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            name = module_name(path)
            if name == "shared.keys":
                continue
            text = path.read_text()
            for root in ("robot/", "zencomp/", "trials/"):
                assert f'"{root}' not in text and f"'{root}" not in text, \
                    f"{name} spells a {root} key"
            if name != "shared.wire":
                assert "msgpack" not in imports_of(path), f"{name} packs msgpack itself"


def test_modules_stay_small() -> None:
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            lines = len(path.read_text().splitlines())
            assert lines <= 300, f"{path.relative_to(ROOT)} has {lines} lines"


def feature_of(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if parts[0] == "services" and len(parts) > 2 and parts[1] in FEATURES \
        else None


def layer_of(name: str) -> str:
    """shared, low, a feature's name, harness, or top (the commands)."""
    if name.split(".")[0] == "shared":
        return "shared"
    if any(name == low or name.startswith(low + ".") for low in LOW):
        return "low"
    if name == HARNESS or name.startswith(HARNESS + "."):
        return "harness"
    return feature_of(name) or "top"


def project_imports(g: dict[str, set[str]], name: str) -> set[str]:
    return {i for i in g[name] if i in g}


def test_every_feature_folder_is_known() -> None:
    folders = {p.name for p in (ROOT / "services").iterdir()
               if (p / "__init__.py").exists()} - {"trials", "perception"}
    assert folders == FEATURES, "a new folder under services/: add it to FEATURES or LOW"


def sideways(g: dict[str, set[str]]) -> set[tuple[str, str]]:
    """Imports from one feature folder into another."""
    return {(m, i) for m in g if (f := feature_of(m)) is not None
            for i in project_imports(g, m) if feature_of(i) not in (None, f)}


def test_feature_folders_never_import_each_other() -> None:
    offenders = sideways(graph())
    assert not offenders, f"sideways imports between features: {sorted(offenders)}"


def test_lower_layers_never_import_upward() -> None:
    g = graph()
    rank = {"shared": 0, "low": 1, "harness": 3, "top": 4}
    offenders = {(m, i) for m in g for i in project_imports(g, m)
                 if rank.get(layer_of(i), 2) > rank.get(layer_of(m), 2)
                 and not (layer_of(m) == "harness" and feature_of(i) in HARNESS_USES)}
    offenders -= {(m, i) for m, i in offenders if layer_of(m) == "top"}
    assert not offenders, f"imports from a lower layer to a higher one: {sorted(offenders)}"


def test_no_import_loop_between_folders() -> None:
    g = graph()

    def folder(name: str) -> str:
        parts = name.split(".")
        return "shared" if parts[0] == "shared" else ".".join(parts[:2])
    edges: dict[str, set[str]] = {}
    for m in g:
        for i in project_imports(g, m):
            if folder(i) not in (folder(m), "services"):
                edges.setdefault(folder(m), set()).add(folder(i))
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> None:
        assert node not in path, f"import loop: {' -> '.join([*path, node])}"
        if node not in done:
            for nxt in edges.get(node, ()):
                visit(nxt, [*path, node])
            done.add(node)
    for node in list(edges):
        visit(node, [])


def test_tasks_never_reach_a_controller() -> None:
    from services.registry import TASKS
    g = graph()
    modules = {TASKS._targets[name].partition(":")[0] for name in TASKS.names()}
    offenders = {m: c for m in modules if (c := reaches(m, "services.controller", g))}
    assert not offenders, f"tasks importing controllers: {offenders}"


def test_the_harness_reaches_parts_only_through_the_registry() -> None:
    g = graph()
    harness = [m for m in g if layer_of(m) == "harness"]
    offenders = {(m, i) for m in harness for i in project_imports(g, m)
                 if feature_of(i) is not None and feature_of(i) not in HARNESS_USES}
    assert harness and not offenders, f"the harness imports parts directly: {offenders}"


def test_the_layer_checks_can_fail() -> None:
    """The rules above see a sideways import when there is one."""
    g = graph()
    g["services.doors.task"] = g["services.doors.task"] | {"services.localiser.task"}
    assert sideways(g) == {("services.doors.task", "services.localiser.task")}
    assert layer_of("shared.tiles") == "shared" and layer_of("services.perception.lines") == "low"
    assert layer_of("services.trials.lockstep") == "harness" and layer_of("services.cli") == "top"
