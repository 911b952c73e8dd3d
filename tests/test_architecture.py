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
SHELLS = {"shared.bus", "shared.inbox", "shared.service", "services.__main__", "services.cli",
          "services.tools", "services.launcher", "services.trials.mirror",
          "services.trials.commands", "services.trials.coordinator", "services.trials.runner",
          "services.health", "services.shells", "services.teleop", "services.viewer.server",
          "services.trials.sync", "services.doctor", "services.record.bus",
          "services.record.commands", "services.foxglove.bridge", "services.preflight",
          "services.given_up"}
# Modules that are the simulator, the scene builder or a sensor model and may drive PyBullet.
PHYSICS = {"services.scene", "services.sim.simulator", "services.lidar.model",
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


def is_shell(name: str) -> bool:
    return name in SHELLS or name.endswith(".__main__")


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
    offenders = {m: chain for m in g if not is_shell(m)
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


def test_campaign_coordination_loads_no_physics_and_no_images() -> None:
    code = ("import sys; import services.trials.coordinator, services.trials.leases; "
            "print(sorted({'pybullet', 'cv2'} & set(sys.modules)))")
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
