"""The package layering of docs/architecture.md, read from every module's imports (ast, so imports inside
functions count too):

    relaymap (launcher, in-process runner)  ->  world | central | agents  ->  protocol  ->  mapcore
    relaymap, world  ->  recording

world, central and agents never import one another; protocol never imports a process package; mapcore
(pure map algorithms) imports none of relaymap's packages; recording (the run as ROS 2 topics) imports
none either, and only the world and the relaymap command import it.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# package -> the first-party packages it may not import
FORBIDDEN = {
    "agents": {"central", "world", "relaymap", "recording"},
    "central": {"agents", "world", "relaymap", "recording"},
    "world": {"agents", "central", "relaymap"},
    "protocol": {"agents", "central", "world", "relaymap", "recording"},
    "mapcore": {"agents", "central", "world", "relaymap", "protocol", "recording"},
    # the run as ROS 2 topics (MCAP, live view, video): below world and relaymap, fed plain data
    "recording": {"agents", "central", "world", "relaymap", "protocol", "mapcore"},
}


def imported_packages(root: Path, path: Path, package: str) -> list[tuple[int, str]]:
    """(line, top-level package) of every import in the module at ``path`` of ``package`` under ``root``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if not node.level:
                out.append((node.lineno, node.module.split(".")[0]))
            elif node.level <= len(path.relative_to(root / package).parts):
                out.append((node.lineno, package))  # relative, inside the package
            elif node.module:  # relative, climbing out to the top level
                out.append((node.lineno, node.module.split(".")[0]))
            else:
                out += [(node.lineno, a.name) for a in node.names]
    return out


def violations(root: Path = ROOT) -> list[str]:
    """Every import of a package by one that may not import it, as "path:line imports package"."""
    found = []
    for package, banned in FORBIDDEN.items():
        for path in sorted((root / package).rglob("*.py")):
            for line, imported in imported_packages(root, path, package):
                if imported in banned:
                    found.append(f"{path.relative_to(root)}:{line} imports {imported}")
    return found


def test_no_forbidden_import_in_the_tree():
    assert violations() == []


def test_every_layered_package_exists():
    for package in FORBIDDEN:
        assert (ROOT / package / "__init__.py").is_file(), package


def test_a_forbidden_import_is_caught(tmp_path):
    for package in (*FORBIDDEN, "relaymap"):
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "agents" / "ok.py").write_text("from mapcore.grid import FREE\nfrom protocol import keys\n")
    (tmp_path / "agents" / "bad.py").write_text("def f():\n    from central.station import Station\n")
    (tmp_path / "mapcore" / "bad.py").write_text("import protocol.codec\nfrom .. import world\n")
    (tmp_path / "world" / "ok.py").write_text("from . import sim\nfrom .sim import World\n")
    assert violations(tmp_path) == [
        "agents/bad.py:2 imports central",
        "mapcore/bad.py:1 imports protocol",
        "mapcore/bad.py:2 imports world",
    ]
