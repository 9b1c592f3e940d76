"""The floors (docs/architecture.md, "The floors"): a module imports only from its own floor or lower ones.

Read from the source with ast, so nothing is imported and a test of the layering cannot be fooled by
what an import happens to pull in; every `import` counts, function-level and TYPE_CHECKING ones too.
"""

from __future__ import annotations

import ast
import re
from functools import lru_cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: Floor -> {unit on it: units of the same floor it may import too}. A unit imports its own modules and
#: any unit of a lower floor; siblings not listed do not import each other. The picture in
#: docs/architecture.md is this table drawn (test_the_picture_is_this_table).
FLOORS = {
    7: {"server": set()},
    6: {"rig.cli": set()},
    5: {"rig.runner": set()},
    4: {"rig.certificates": set(), "rig.store": set()},
    3: {"rig.plans": set()},
    2: {"rig.stand": set(), "rig.probe": set(), "rig.sim": {"rig.stand", "rig.probe"}},
    1: {"rig.calibration": set(), "rig.transport": set()},
    0: {"rig": {"rig.json_values", "rig.resources", "rig.errors"},
        "rig.json_values": {"rig", "rig.errors"}, "rig.resources": {"rig", "rig.errors"}, "rig.errors": {"rig"}},
}
FLOOR_OF = {unit: floor for floor, units in FLOORS.items() for unit in units}
SIBLINGS = {unit: allowed for units in FLOORS.values() for unit, allowed in units.items()}

#: The issue's own sentences, each a test of its own (the floors imply them; a failure names the rule).
NEVER = {
    "rig": {"server"},
    "rig.calibration": {"rig.store", "rig.runner", "rig.cli", "server"},
    "rig.certificates": {"rig.store", "rig.runner", "rig.cli", "server"},
    "rig.plans": {"rig.store", "rig.runner", "rig.cli", "server"},
    "rig.store": {"rig.runner", "rig.cli", "server"},
    "rig.runner": {"rig.cli", "server"},
}

#: Pure floors: no file, no database, no operating-system call.
PURE = ("rig/calibration", "rig/certificates")
FILE_METHODS = {"open", "read_text", "read_bytes", "write_text", "write_bytes", "mkdir", "unlink", "rmdir",
                "touch", "stat", "exists", "is_file", "is_dir", "iterdir", "glob", "rglob", "chmod", "savetxt",
                "loadtxt", "tofile", "fromfile"}
IO_MODULES = {"sqlite3", "sqlite_utils", "shutil", "tempfile", "subprocess", "socket", "glob", "serial"}
OS_ALLOWED = {"PathLike", "fspath"}  # names of os that are types or string conversions, not calls on files
#: The one documented exception: signing.py is also the standalone offline verifier a customer runs alone
#: (`python signing.py --trust LAB.pub.pem cert.json`), so it reads the files it is given, there only.
IO_EXCEPTIONS = {("rig/certificates/signing.py", name) for name in ("main", "read_certificate_file", "_as_public_key")}


def source_files() -> list[Path]:
    return sorted([*REPO.glob("rig/**/*.py"), *REPO.glob("server/**/*.py")])


def module_of(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def unit_of(module: str) -> str:
    """The floor's unit a dotted name belongs to: server, rig.<package or top-level module>, or rig."""
    parts = module.split(".")
    if parts[0] == "server":
        return "server"
    if len(parts) > 1 and ((REPO / "rig" / parts[1]).is_dir() or (REPO / "rig" / f"{parts[1]}.py").is_file()):
        return f"rig.{parts[1]}"
    return "rig"


@lru_cache(maxsize=None)
def tree_of(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), str(path))


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, dotted name) of every import of rig or server: the module, and module.name for each name
    taken from it (so `from rig import store` is rig.store, and `from x import _y` shows _y)."""
    module = module_of(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree_of(path)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package.split(".")[:len(package.split(".")) - node.level + 1])
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module
            found.append((node.lineno, target))
            found += [(node.lineno, f"{target}.{alias.name}") for alias in node.names]
    return [(line, name) for line, name in found if name.split(".")[0] in ("rig", "server")]


def edges() -> list[tuple[str, int, str, str]]:
    """(file, line, importing unit, imported unit) of every import that leaves its unit."""
    found = []
    for path in source_files():
        source = unit_of(module_of(path))
        for line, name in imports(path):
            target = unit_of(name)
            if target != source:
                found.append((str(path.relative_to(REPO)), line, source, target))
    return sorted(set(found))


def test_every_unit_has_a_floor():
    units = {unit_of(module_of(path)) for path in source_files()}
    assert units - set(FLOOR_OF) == set(), "a new package or top-level module of rig: give it a floor here " \
                                           "and in docs/architecture.md"


def test_a_module_imports_only_its_own_floor_or_lower_ones():
    wrong = [f"{file}:{line}: {source} (floor {FLOOR_OF[source]}) imports {target} (floor {FLOOR_OF[target]})"
             for file, line, source, target in edges()
             if FLOOR_OF[target] > FLOOR_OF[source]
             or (FLOOR_OF[target] == FLOOR_OF[source] and target not in SIBLINGS[source])]
    assert wrong == []


@pytest.mark.parametrize("source", sorted(NEVER))
def test_the_issues_rules(source):
    wrong = [f"{file}:{line}: {unit} imports {target}" for file, line, unit, target in edges()
             if (unit == source or (source == "rig" and unit.startswith("rig"))) and target in NEVER[source]]
    assert wrong == []


def _owner_of_private(name: str) -> str | None:
    """The package a private part of a dotted name belongs to (None if no part is private): the package
    holding the private module, or holding the module that holds the private name."""
    parts = name.split(".")
    for index, part in enumerate(parts):
        if part.startswith("_") and not part.startswith("__"):
            holder = REPO.joinpath(*parts[:index])
            return ".".join(parts[:index] if holder.is_dir() else parts[:index - 1])
    return None


def test_no_module_imports_a_private_module_or_name_of_another_package():
    wrong = []
    for path in source_files():
        module = module_of(path)
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for line, name in imports(path):
            owner = _owner_of_private(name)
            if owner is not None and package != owner and not package.startswith(owner + "."):
                wrong.append(f"{path.relative_to(REPO)}:{line}: {name} is private to {owner}")
    assert wrong == []


def _io_calls(path: Path) -> list[str]:
    """What in one file touches files, the database or the OS, outside the documented exceptions."""
    relative = str(path.relative_to(REPO))
    found = []

    def visit(node, function: str | None):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and function is None:
            function = node.name
        if (relative, function) not in IO_EXCEPTIONS:
            where = f"{relative}:{getattr(node, 'lineno', '?')}"
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "open":
                found.append(f"{where}: open()")
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in FILE_METHODS:
                found.append(f"{where}: .{node.func.attr}()")
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "os" \
                    and node.attr not in OS_ALLOWED:
                found.append(f"{where}: os.{node.attr}")
            if isinstance(node, ast.Import):
                found.extend(f"{where}: import {a.name}" for a in node.names if a.name.split(".")[0] in IO_MODULES)
            if isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").split(".")[0] \
                    in IO_MODULES | {"os"}:
                found.append(f"{where}: from {node.module} import ...")
        for child in ast.iter_child_nodes(node):
            visit(child, function)

    visit(tree_of(path), None)
    return found


@pytest.mark.parametrize("folder", PURE)
def test_the_pure_floors_do_no_io(folder):
    found = [call for path in sorted((REPO / folder).glob("**/*.py")) for call in _io_calls(path)]
    assert found == []


def test_the_io_check_sees_what_it_should(tmp_path, monkeypatch):
    """The checker itself: each kind of I/O in a pure module is found, and the exception is signing's main."""
    monkeypatch.setitem(globals(), "REPO", tmp_path)
    folder = tmp_path / "rig" / "certificates"
    folder.mkdir(parents=True)
    text = ("import os, sqlite3\nfrom pathlib import Path\n\ndef f(p):\n    open(p)\n"
            "    Path(p).write_bytes(b'')\n    os.remove(p)\n\ndef main():\n    open('x')\n"
            "\ndef g(p: os.PathLike):\n    return 'a'.replace('a', 'b')\n")
    for name in ("sample.py", "signing.py"):
        (folder / name).write_text(text)
    found = {name: [call.split(": ", 1)[1] for call in _io_calls(folder / name)]
             for name in ("sample.py", "signing.py")}
    assert found["sample.py"] == ["import sqlite3", "open()", ".write_bytes()", "os.remove", "open()"]
    assert found["signing.py"] == ["import sqlite3", "open()", ".write_bytes()", "os.remove"]


def test_the_picture_is_this_table():
    """docs/architecture.md draws the floors (lowest at the bottom): each line `N  unit  unit ...`."""
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text.split("## The floors", 1)[1]
    picture = section.split("```", 2)[1]
    drawn = {}
    for line in picture.splitlines():
        match = re.match(r"\s*floor (\d)\s+(.*)", line)
        if match:
            names = re.findall(r"(?<![\w/])(server/|rig/\w+(?:\.py)?)", match.group(2))
            drawn[int(match.group(1))] = {name.removesuffix(".py").rstrip("/").replace("/", ".") for name in names}
    expected = {floor: set(units) - {"rig"} for floor, units in FLOORS.items()}
    assert drawn == expected
    assert list(drawn) == sorted(drawn, reverse=True), "the lowest floor is drawn at the bottom"
