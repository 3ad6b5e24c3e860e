"""The package's walls: a room per stage of the data's path, imports run downhill (no cycle between modules or
between rooms, and no stage imports one that comes after it), nothing imports another module's underscore names,
only ``envs/`` touches the env's internals (its ``Fleet``), a scene folder's file names live in its contract
module alone, and no length is a bare number that silently assumes the 1/10-scale town."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# where each installed package lives in the repo (pyproject.toml's package-dir)
PACKAGES = {"nerfgym": ROOT / "nerfgym", "nerfgym.envs": ROOT / "envs", "nerfgym.agents": ROOT / "agents"}


def package_modules() -> dict[str, Path]:
    """Module name -> file, for every module of the installed package."""
    out = {}
    for name, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([name, *parts])] = path
    return out


MODULES = package_modules()


def imports(path: Path) -> list[tuple[str, str | None, int]]:
    """(module, imported name or None, line) of every nerfgym import in a file, function-level ones included."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(a.name, None, node.lineno) for a in node.names if a.name.split(".")[0] == "nerfgym"]
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "nerfgym":
            for a in node.names:  # "from nerfgym.field import voxel_kernels" imports a module
                sub = f"{node.module}.{a.name}"
                found.append((sub, None, node.lineno) if sub in MODULES else (node.module, a.name, node.lineno))
    return found


def room(module: str) -> str:
    """The stage a module belongs to: its subpackage (nerfgym.field, nerfgym.envs, ...) or, for a top-level
    module (nerfgym.cameras, nerfgym.io, ...), itself."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else module


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_walker_sees_the_package():
    assert {"nerfgym.envs.city", "nerfgym.agents.expert", "nerfgym.bake.run", "nerfgym.scene_folder",
            "nerfgym.grid"} <= set(MODULES)
    assert ("nerfgym.envs.control", "pure_pursuit") in {(m, n) for m, n, _ in imports(MODULES["nerfgym.agents.expert"])}
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycle_between_modules_or_rooms():
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    rooms: dict[str, set[str]] = {}
    for module, path in MODULES.items():
        for target, _, _ in imports(path):
            if target in MODULES and target != module:
                graph[module].add(target)
                if room(target) != room(module):
                    rooms.setdefault(room(module), set()).add(room(target))
    assert cycles(graph) == [], "import cycle between modules"
    assert cycles(rooms) == [], "import cycle between rooms (subpackages and top-level modules)"


def test_no_import_of_another_modules_underscore_names():
    bad = []
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text())
        aliases = {a.asname or a.name: f"{n.module}.{a.name}" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                   and n.module and n.module.startswith("nerfgym") for a in n.names}
        for target, name, line in imports(path):
            if name is not None and name.startswith("_") and target != module:
                bad.append(f"{path.relative_to(ROOT)}:{line}: from {target} import {name}")
        for node in ast.walk(tree):  # vk._march, where vk is an imported nerfgym module
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and isinstance(node.value, ast.Name) and aliases.get(node.value.id) in MODULES):
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.value.id}.{node.attr}")
    assert bad == []


# the data's path, aerial images -> field -> bake -> scene -> env -> policy -> report: a room per stage
STAGES = ("town", "capture", "data", "ingest", "field", "bake", "render", "envs", "agents", "experiments", "cli")
# what a stage may not import: those after it on the path (the renderers and the env only load what the bake wrote)
UPHILL = {
    "nerfgym.ingest": {"nerfgym.field", "nerfgym.bake", "nerfgym.render", "nerfgym.envs", "nerfgym.agents",
                       "nerfgym.experiments", "nerfgym.cli"},
    "nerfgym.field": {"nerfgym.bake", "nerfgym.render", "nerfgym.envs", "nerfgym.agents", "nerfgym.experiments"},
    "nerfgym.bake": {"nerfgym.envs", "nerfgym.agents", "nerfgym.experiments", "nerfgym.cli"},
    "nerfgym.render": {"nerfgym.field", "nerfgym.bake", "nerfgym.envs", "nerfgym.agents", "nerfgym.experiments"},
    "nerfgym.envs": {"nerfgym.capture", "nerfgym.field", "nerfgym.bake", "nerfgym.agents", "nerfgym.experiments",
                     "nerfgym.cli"},
    "nerfgym.agents": {"nerfgym.capture", "nerfgym.field", "nerfgym.bake", "nerfgym.experiments", "nerfgym.cli"},
    "nerfgym.experiments": {"nerfgym.cli"},
}
CONTRACTS = ("nerfgym.errors", "nerfgym.io", "nerfgym.cameras", "nerfgym.grid", "nerfgym.scene_folder", "nerfgym.scale",
             "nerfgym.cars")


def test_a_room_per_stage_of_the_data_path():
    rooms = {room(m) for m in MODULES}
    assert {f"nerfgym.{stage}" for stage in STAGES} <= rooms
    for stage in STAGES:
        folder = PACKAGES.get(f"nerfgym.{stage}", ROOT / "nerfgym" / stage)
        assert (folder / "__init__.py").is_file(), f"{stage}: a package (a folder of modules), not a module"


def test_no_stage_imports_one_after_it():
    bad = [f"{MODULES[m].relative_to(ROOT)}:{line}: {target}" for m in MODULES
           for target, _, line in imports(MODULES[m]) if room(target) in UPHILL.get(room(m), ())]
    bad += [f"{MODULES[m].relative_to(ROOT)}:{line}: {target}" for m in MODULES if m in CONTRACTS
            for target, _, line in imports(MODULES[m]) if room(target) not in CONTRACTS]
    assert bad == []


def test_the_scene_folders_file_names_live_in_its_contract():
    """``surface.npz``, ``volumetric.npz``, ``baked.npz`` and the two JSON files are named in scene_folder.py alone;
    the bake that writes them and the env that reads them import the names."""
    names = re.compile(r"""["'](surface|volumetric|baked)\.npz["']|["'](road_network|scene)\.json["']""")
    bad = [f"{path.relative_to(ROOT)}:{i}" for path in MODULES.values() if path.name != "scene_folder.py"
           for i, line in enumerate(path.read_text().splitlines(), 1) if names.search(line)]
    assert bad == []


def test_only_envs_touch_the_fleet():
    pattern = re.compile(r"\b_?fleet\b|\bFleet\b")
    bad = [f"{path.relative_to(ROOT)}:{i}" for folder in ("nerfgym", "agents", "examples", "benchmarks", "ablations",
                                                          "tests")
           for path in (ROOT / folder).rglob("*.py") if path.name != Path(__file__).name
           for i, line in enumerate(path.read_text().splitlines(), 1) if pattern.search(line)]
    assert bad == []


# the units of a length, an area, a speed or a density per metre in a comment or a docstring
LENGTH_UNIT = re.compile(r"\[(m|m/s|m\^2|1/m)[\],;]")
SCALE_FREE = ("nerfgym/scale.py", "nerfgym/cars.py")  # the definitions themselves: the scale, the cars' profiles
# lengths that do not follow the scene yet, each with the reason (the note of issue 38 names them)
NOT_YET: dict[str, str] = {}


def test_no_length_silently_assumes_the_reference_towns_scale():
    """A module constant in metres says it is a value at scale 1 (its comment, or the comment block over it, says
    "at scale 1": code multiplies it by the scene's scale), and a config field in metres with a nonzero number as
    its default follows the scene (``follows_scale``, or None filled from the car's profile) unless its docstring
    says why it does not ("any scale")."""
    bad = []
    for path in MODULES.values():
        rel = str(path.relative_to(ROOT))
        if rel in SCALE_FREE or rel in NOT_YET:
            continue
        lines = path.read_text().splitlines()
        for i, line in enumerate(lines):
            constant = re.match(r"^[A-Z][A-Z0-9_, ]* = [^#]*#(.*)$", line)
            if constant and LENGTH_UNIT.search(constant.group(1)):
                block = [line]
                for above in reversed(lines[:i]):  # the comments and constants right over it
                    if not above.strip() or not re.match(r"^(#|[A-Z][A-Z0-9_, ]* = )", above):
                        break
                    block.append(above)
                if not any("at scale 1" in b or "any scale" in b for b in block):
                    bad.append(f"{rel}:{i + 1}: {line.strip()}")
            field = re.match(r"^    [a-z_0-9]+: float = ([0-9.e-]+)\s*$", line)
            if field and float(field.group(1)) != 0 and not lines[i + 1].strip().startswith('"""'):
                owner = next((b for b in reversed(lines[:i]) if b.startswith("class ")), "")
                if re.match(r"class \w*Config\b", owner):  # a config's number says its unit (MCLConfig.refine_xy)
                    bad.append(f"{rel}:{i + 1}: {line.strip()} (no docstring to say its unit)")
            elif field and float(field.group(1)) != 0:
                doc = [lines[i + 1]]
                while not (doc[-1].rstrip().endswith('"""') and len(doc[-1].strip()) > 3 or len(doc) > 1
                           and doc[-1].rstrip().endswith('"""')):
                    doc.append(lines[i + len(doc) + 1])
                text = " ".join(doc)
                if LENGTH_UNIT.search(text) and "any scale" not in text:
                    bad.append(f"{rel}:{i + 1}: {line.strip()}")
    assert bad == [], "lengths that assume the reference town's size:\n" + "\n".join(bad)
