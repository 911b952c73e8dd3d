"""The floor plan: every folder's layer, where Zenoh and PyBullet may be, and nothing else.

The rules are per folder (:data:`FOLDERS`); no module is named here. A module belongs to the
longest folder that prefixes its name. Imports go to the same folder or a lower layer; the
part folders (layer 2) never import each other, and a folder above them reaches a part only
through the registry unless its row names that part.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("shared", "services")
PARTS = 2  # the layer of the part folders: a sensor, a controller, an evaluator, a service


@dataclass(frozen=True)
class Folder:
    """A folder's rules.

    ``bus``: ``"none"``, no module reaches Zenoh (``__main__`` modules excepted);
    ``"shells"``, a module reaches Zenoh only if it imports it or ``shared.bus`` itself (so
    a pure module that imports a shell fails); ``"all"``, any module may.
    ``physics``: its modules may import PyBullet. ``parts``: the part folders it may import
    directly (``"*"`` for all)."""

    layer: int
    bus: str = "none"
    physics: bool = False
    parts: frozenset[str] | str = frozenset()


def _f(layer: int, bus: str = "none", physics: bool = False, parts: str = "") -> Folder:
    return Folder(layer, bus, physics, "*" if parts == "*" else frozenset(parts.split()))


FOLDERS = {
    "shared": _f(0),                         # messages, keys, codec, roles, geometry, worlds
    "shared.bus": _f(0, "all"),              # the one home of Zenoh sessions
    "services.core": _f(1, "shells", True),  # registry, plug-ins, part mains, PyBullet scene
    "services.perception": _f(1),            # LiDAR lines, door and patch detectors
    "services.sim": _f(PARTS, physics=True),
    "services.lidar": _f(PARTS, physics=True),
    "services.camera": _f(PARTS, physics=True),
    "services.controller": _f(PARTS),
    "services.localiser": _f(PARTS),
    "services.coverage": _f(PARTS),
    "services.doors": _f(PARTS),
    "services.joystick": _f(PARTS),
    "services.evaluator": _f(PARTS, "shells"),
    "services.record": _f(PARTS, "shells"),
    "services.viewer": _f(PARTS, "shells"),
    "services.foxglove": _f(PARTS, "shells"),
    "services.router": _f(PARTS, "all"),
    "services.ros2": _f(PARTS, "shells"),    # rmw_zenoh's keys and tokens
    "services.trials": _f(3, "shells", parts="services.sim services.record"),
    "services.gym": _f(4, parts="services.sim"),
    "services.up": _f(5, "all", parts="*"),
    "services.cli": _f(5, "all", parts="*"),
    "services": _f(6, "all"),                # only __init__ and __main__ (python -m services)
}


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


def folder_of(name: str) -> str:
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in FOLDERS:
            return ".".join(parts[:n])
    raise AssertionError(f"{name} is in no folder of FOLDERS")


def project_imports(g: dict[str, set[str]], name: str) -> set[str]:
    return {i for i in g[name] if i in g}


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


def imports_the_bus(name: str, g: dict[str, set[str]]) -> bool:
    return any(i.split(".")[0] == "zenoh" or i == "shared.bus" or i.startswith("shared.bus.")
               for i in g[name])


def bus_offences(g: dict[str, set[str]]) -> dict[str, str]:
    """Modules that reach Zenoh against their folder's ``bus`` rule, with why."""
    bad: dict[str, str] = {}
    for m in g:
        rule = FOLDERS[folder_of(m)].bus
        if rule == "all" or m.endswith(".__main__") or not (chain := reaches(m, "zenoh", g)):
            continue
        if rule == "none":
            bad[m] = " -> ".join(chain)
        elif not imports_the_bus(m, g):
            bad[m] = "reaches the bus through " + " -> ".join(chain)
    return bad


def layer_offences(g: dict[str, set[str]]) -> set[tuple[str, str]]:
    """Imports upward, sideways between part folders, or to a part a row does not name."""
    bad = set()
    for m in g:
        fm = folder_of(m)
        own = FOLDERS[fm]
        for i in project_imports(g, m):
            fi = folder_of(i)
            if fi == fm:
                continue
            to = FOLDERS[fi]
            upward = to.layer > own.layer or (to.layer == own.layer and own.layer != 0)
            unnamed_part = to.layer == PARTS and own.layer > PARTS and own.parts != "*" \
                and fi not in own.parts
            if upward or unnamed_part:
                bad.add((m, i))
    return bad


def test_every_folder_has_a_row_and_the_top_holds_no_modules() -> None:
    folders = {module_name(p.parent) for pkg in PACKAGES for p in (ROOT / pkg).rglob("__init__.py")}
    assert {f for f in folders if folder_of(f) == "services" and f != "services"} == set(), \
        "a new folder under services/: give it a row in FOLDERS"
    loose = {p.name for p in (ROOT / "services").glob("*.py")} - {"__init__.py", "__main__.py"}
    assert not loose, f"modules at the top of services/: {sorted(loose)}; put them in a folder"


def test_imports_go_down_and_never_sideways() -> None:
    offenders = layer_offences(graph())
    assert not offenders, f"imports against the floor plan: {sorted(offenders)}"


def test_zenoh_only_where_a_folder_allows_it() -> None:
    offenders = bus_offences(graph())
    assert not offenders, f"modules reaching the bus against their folder's rule: {offenders}"


def test_pybullet_only_in_physics_folders() -> None:
    g = graph()
    direct = {m for m, imps in g.items() if any(i.split(".")[0] == "pybullet" for i in imps)}
    assert direct, "the check can see PyBullet"
    offenders = {m for m in direct if not FOLDERS[folder_of(m)].physics}
    assert not offenders, f"pybullet imported outside the physics folders: {offenders}"
    shared_offenders = {m: c for m in g if m.startswith("shared")
                        if (c := reaches(m, "pybullet", g))}
    assert not shared_offenders


def test_no_sensor_reaches_the_simulator_package() -> None:
    from services.core.registry import SENSORS
    g = graph()
    sensor_modules = [m for m in g for s in SENSORS.names() if m.startswith(f"services.{s}")]
    assert sensor_modules
    offenders = {m: chain for m in sensor_modules if (chain := reaches(m, "services.sim", g))}
    assert not offenders, f"sensors reaching the simulator: {offenders}"


def test_tasks_never_reach_a_controller() -> None:
    from services.core.registry import TASKS
    g = graph()
    modules = {TASKS._targets[name].partition(":")[0] for name in TASKS.names()}
    offenders = {m: c for m in modules if (c := reaches(m, "services.controller", g))}
    assert not offenders, f"tasks importing controllers: {offenders}"


def test_no_import_loop_between_folders() -> None:
    g = graph()
    edges: dict[str, set[str]] = {}
    for m in g:
        for i in project_imports(g, m):
            if folder_of(i) != folder_of(m):
                edges.setdefault(folder_of(m), set()).add(folder_of(i))
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> None:
        assert node not in path, f"import loop: {' -> '.join([*path, node])}"
        if node not in done:
            for nxt in edges.get(node, ()):
                visit(nxt, [*path, node])
            done.add(node)
    for node in list(edges):
        visit(node, [])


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


def test_the_rules_fail_on_each_kind_of_offence() -> None:
    """Each rule sees the offence it exists for, on a copy of the real graph."""
    g = graph()
    assert not layer_offences(g) and not bus_offences(g)
    sideways = {**g, "services.doors.task": g["services.doors.task"] | {"services.localiser.task"}}
    upward = {**g, "shared.tiles": g["shared.tiles"] | {"services.core.registry"}}
    to_a_part = {**g, "services.gym.envs": g["services.gym.envs"] | {"services.camera.model"}}
    assert layer_offences(sideways) == {("services.doors.task", "services.localiser.task")}
    assert layer_offences(upward) == {("shared.tiles", "services.core.registry")}
    assert layer_offences(to_a_part) == {("services.gym.envs", "services.camera.model")}
    pure_on_bus = {**g, "services.controller.plan": g["services.controller.plan"] | {"zenoh"}}
    core_to_shell = {**g, "services.viewer.feed": g["services.viewer.feed"] | {"shared.bus"},
                     "services.viewer.world_json": g["services.viewer.world_json"]
                     | {"services.viewer.feed"}}
    assert set(bus_offences(pure_on_bus)) == {"services.controller.plan"}
    assert "services.viewer.world_json" in bus_offences(core_to_shell)
    assert folder_of("services.sim.simulator") == "services.sim"
    assert folder_of("shared.bus.inbox") == "shared.bus" and folder_of("shared.tiles") == "shared"
