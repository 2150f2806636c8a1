"""The engine's layers, from the source: the engine, the step kinds and the vocabulary
import no protocol parsing and no command-line face, not even through another module
(the import-linter contracts in pyproject.toml say the same for `lint-imports`), and
none of them imports a private name of another package."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ("rig.engine", "rig.steps", "rig.vocabulary")
FACES = ("rig.cli", "rig.runcmd", "rig.daemon", "rig.report")
FORBIDDEN = {"rig.engine": ("rig.protocol", *FACES),
             "rig.steps": ("rig.protocol", "rig.engine", "rig.acquisition", "rig.storage",
                           "drivers", "simulators", *FACES),
             "rig.vocabulary": ("rig.protocol", "rig.engine", "rig.steps", "rig.acquisition",
                                "rig.storage", "drivers", "simulators", *FACES)}


def module_of(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def path_of(module: str) -> Path | None:
    base = ROOT.joinpath(*module.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


@functools.cache
def imports(path: Path) -> list[tuple[str, str | None, int]]:
    """(module, name or None, line) of every import that runs (anywhere in the file, but
    not under ``if TYPE_CHECKING:``, which names types and loads nothing)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if (isinstance(node, ast.If) and isinstance(node.test, ast.Name)
                and node.test.id == "TYPE_CHECKING"):
            skip |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    out: list[tuple[str, str | None, int]] = []
    package = module_of(path) if path.name == "__init__.py" else module_of(path).rpartition(".")[0]
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, *([base] if base else [])])
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub, None, node.lineno) if path_of(sub) else
                           (base, a.name, node.lineno))
    return out


@functools.cache
def reached(start: str) -> dict[str, list[str]]:
    """Every module of the project ``start`` loads, with the chain that loads it."""
    chains = {start: [start]}
    todo = [start]
    while todo:
        module = todo.pop()
        path = path_of(module)
        if path is None:
            continue
        for target, _, _ in imports(path):
            # importing a.b.c runs a and a.b first
            parts = target.split(".")
            for n in range(1, len(parts) + 1):
                mod = ".".join(parts[:n])
                if mod not in chains and path_of(mod) is not None:
                    chains[mod] = [*chains[module], mod]
                    todo.append(mod)
    return chains


def sources(package: str) -> list[Path]:
    return sorted(ROOT.joinpath(*package.split(".")).rglob("*.py"))


def test_the_engine_the_kinds_and_the_vocabulary_stay_below_the_parser_and_the_faces():
    broken = []
    for package, forbidden in FORBIDDEN.items():
        for path in sources(package):
            for chain in reached(module_of(path)).values():
                bad = [i for i, m in enumerate(chain)
                       if any(m == f or m.startswith(f + ".") for f in forbidden)]
                if bad:  # the chain up to the first module it may not load
                    broken.append(" -> ".join(chain[:bad[0] + 1]))
    assert not broken, "\n".join(sorted(set(broken)))


def test_no_private_name_of_another_package_is_imported():
    broken = []
    for package in CHECKED:
        for path in sources(package):
            for module, name, line in imports(path):
                if module.startswith(package + ".") or module == package:
                    continue
                private = [p for p in module.split(".") if p.startswith("_")]
                if (name or "").startswith("_") or (private and module != "__future__"):
                    broken.append(f"{path.relative_to(ROOT)}:{line} {module} {name or ''}")
    assert not broken, "\n".join(broken)


def test_the_check_sees_a_forbidden_import_through_another_module():
    """The closure follows imports inside functions and packages on the way."""
    chain = reached("rig.engine.session")
    assert "rig.storage.runfile" in chain  # imported inside a function, via the package
    assert chain["rig.steps.pull"][:2] == ["rig.engine.session", "rig.engine.runner"]
    assert "rig.protocol" in reached("rig.runcmd")
