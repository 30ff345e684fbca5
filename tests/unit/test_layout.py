"""The package's rooms import one way: from the node down to the stages, never back up.

Read from the source with ``ast`` (nothing is imported), so a new import that climbs a layer,
or a runtime module that reaches into the tools, the simulator or the test harness, fails here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "catkin_ws" / "src"
PF = "person_following"

# Each room may import only rooms of a lower rank (and itself). The stages are the low ranks;
# the node wires them; the tools, the simulator and the harness sit above the runtime.
RANK = {
    "boxes": 0,
    "detection": 1,
    "io": 1,
    "tracking": 2,
    "ranging": 2,
    "control": 3,
    "pipeline": 4,
    "params": 5,
    "annotate": 5,
    "messages": 5,
    "outputs_node": 6,
    "node": 7,
    "testing": 8,
    "tools": 9,
    "sim": 9,
}
RUNTIME = {room for room, rank in RANK.items() if rank <= RANK["node"]}


def _module_name(path: Path, base: Path) -> tuple[list[str], bool]:
    parts = list(path.relative_to(base).with_suffix("").parts)
    if parts[-1] == "__init__":
        return parts[:-1], True
    return parts, False


def imported_modules(path: Path, base: Path) -> set[str]:
    """Absolute names of every module that ``path`` imports (relative imports resolved)."""
    parts, is_pkg = _module_name(path, base)
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = parts if is_pkg else parts[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                module = ".".join(anchor + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.add(module)
            found.update(f"{module}.{alias.name}" for alias in node.names)
    return found


def room_of(module: str) -> str | None:
    """The room of a person_following module: its first name below the package, if ranked."""
    names = module.split(".")
    if names[0] != PF or len(names) < 2:
        return None
    return names[1] if names[1] in RANK else None


def _edges() -> list[tuple[str, str, str]]:
    base = SRC / PF / "src"
    edges = []
    for path in sorted((base / PF).rglob("*.py")):
        parts, _ = _module_name(path, base)
        here = room_of(".".join(parts))
        if here is None:
            continue
        for module in imported_modules(path, base):
            there = room_of(module)
            if there is not None and there != here:
                edges.append((str(path.relative_to(base)), here, there))
    return edges


def test_every_module_lives_in_a_ranked_room() -> None:
    base = SRC / PF / "src" / PF
    top = {p.stem for p in base.glob("*.py") if p.stem != "__init__"}
    rooms = {p.name for p in base.iterdir() if (p / "__init__.py").exists()}
    assert top | rooms <= set(RANK), f"rank these: {sorted((top | rooms) - set(RANK))}"


def test_rooms_import_only_lower_rooms() -> None:
    climbing = [e for e in _edges() if RANK[e[2]] >= RANK[e[1]]]
    assert not climbing, "\n".join(f"{f}: {a} imports {b}" for f, a, b in climbing)


def test_the_runtime_never_imports_the_tools_the_simulator_or_the_harness() -> None:
    leaks = [e for e in _edges() if e[1] in RUNTIME and e[2] not in RUNTIME]
    assert not leaks, "\n".join(f"{f}: {a} imports {b}" for f, a, b in leaks)


@pytest.mark.parametrize("pkg", ["person_following", "navbot", "operator_station"])
def test_the_wire_protocol_and_the_stages_stay_ros_free(pkg: str) -> None:
    """Only the ROS wiring imports rospy: the node modules, the simulator's and the tools'."""
    base = SRC / pkg / "src"
    ros_modules = []
    for path in sorted((base / pkg).rglob("*.py")):
        if "rospy" in imported_modules(path, base):
            ros_modules.append(".".join(_module_name(path, base)[0]))
    core = [m for m in ros_modules if room_of(m) in RUNTIME and not m.endswith(("node", "_node"))]
    assert not core, f"the ROS-free core imports rospy: {core}"


def test_the_rank_check_sees_a_climbing_import(tmp_path: Path) -> None:
    """The checker itself: a stage importing the pipeline is found."""
    pkg = tmp_path / PF / "tracking"
    pkg.mkdir(parents=True)
    (tmp_path / PF / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    bad = pkg / "tracker.py"
    bad.write_text("from ..pipeline import Pipeline\nfrom person_following.boxes import iou\n")
    found = {room_of(m) for m in imported_modules(bad, tmp_path)} - {None}
    assert found == {"pipeline", "boxes"}
    assert RANK["pipeline"] > RANK["tracking"]


def _imports_of(pkg: str, skip: tuple[str, ...] = ()) -> dict[str, set[str]]:
    """Each module of ``pkg`` (but those under ``skip``): the top-level packages it imports."""
    base = SRC / pkg / "src"
    out = {}
    for path in sorted((base / pkg).rglob("*.py")):
        name = ".".join(_module_name(path, base)[0])
        if name.startswith(skip):
            continue
        out[name] = {m.split(".")[0] for m in imported_modules(path, base)}
    return out


def test_the_follower_imports_the_motor_bridge_only_in_the_simulator() -> None:
    """What the nodes share is robot_common's; only sim/, which simulates navbot's robot,
    imports navbot (its odometry model and its defaults)."""
    bridged = [m for m, imports in _imports_of(PF, (f"{PF}.sim",)).items() if "navbot" in imports]
    assert not bridged, f"person_following imports navbot outside sim/: {bridged}"
    station = [m for m, imports in _imports_of("operator_station").items() if "navbot" in imports]
    assert not station, f"operator_station imports navbot: {station}"


def test_the_shared_package_imports_none_of_the_nodes() -> None:
    nodes = {"navbot", PF, "operator_station"}
    up = {m: sorted(i & nodes) for m, i in _imports_of("robot_common").items() if i & nodes}
    assert not up, f"robot_common imports a node's package: {up}"


PACKAGES = ("person_following", "navbot", "operator_station", "robot_common")
MAX_MODULE_LINES = 500  # a module a reader holds in one sitting
MAX_ROOT_MODULES = 10  # beyond that a package's root wants rooms


def test_modules_are_held_in_one_sitting_and_roots_stay_small() -> None:
    long = []
    crowded = []
    for pkg in PACKAGES:
        root = SRC / pkg / "src" / pkg
        for path in sorted(root.rglob("*.py")):
            lines = len(path.read_text().splitlines())
            if lines > MAX_MODULE_LINES:
                long.append(f"{path.relative_to(SRC)}: {lines} lines")
        modules = [p for p in root.glob("*.py") if p.stem != "__init__"]
        if len(modules) > MAX_ROOT_MODULES:
            crowded.append(f"{pkg}: {len(modules)} modules in its root")
    assert not long and not crowded, "\n".join(long + crowded)
