"""An import-linter contract type the built-in ones lack: no private names across packages.

``from rig.runcmd import _sim_rig`` in ``rig.daemon.rigs`` (as it was) compiles and runs, and ties
the daemon to a helper its owner may rename at any time. The contract reads every
``from X import _name`` (and ``import X._mod``) in the checked packages and breaks when
the importer is not a module of the package that owns the name (a subpackage is
another package). Declared in
pyproject.toml (``[tool.importlinter] contract_types``), run by ``lint-imports``.
"""

from __future__ import annotations

import ast
import importlib.util
from dataclasses import dataclass
from pathlib import Path

from importlinter.application import output
from importlinter.domain import fields
from importlinter.domain.contract import Contract, ContractCheck


@dataclass(frozen=True)
class PrivateImport:
    importer: str
    line: int
    imported: str
    name: str


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _package(module: str, is_package: bool) -> str:
    return module if is_package else module.rpartition(".")[0]


def _owner(module: str) -> str:
    """The package a module's private names belong to: the module's own package."""
    spec = importlib.util.find_spec(module)
    is_package = bool(spec and spec.submodule_search_locations is not None)
    return _package(module, is_package)


def _inside(importer_pkg: str, owner: str) -> bool:
    # Sibling modules share their privates; a subpackage (rig.daemon) is another package
    # than its parent (rig).
    return importer_pkg == owner


def private_imports(modules: list[str]) -> list[PrivateImport]:
    """Every import of a private name from outside the package that owns it."""
    found: list[PrivateImport] = []
    for module in sorted(modules):
        spec = importlib.util.find_spec(module)
        if spec is None or not spec.origin or not spec.origin.endswith(".py"):
            continue
        importer_pkg = _package(module, spec.submodule_search_locations is not None)
        tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"), spec.origin)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                owner = _owner(node.module)
                for alias in node.names:
                    if _is_private(alias.name) and not _inside(importer_pkg, owner):
                        found.append(PrivateImport(module, node.lineno, node.module,
                                                   alias.name))
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    parts = alias.name.split(".")
                    for i, part in enumerate(parts):
                        owner = ".".join(parts[:i])
                        if _is_private(part) and owner and not _inside(importer_pkg, owner):
                            found.append(PrivateImport(module, node.lineno, owner, part))
    return found


class PrivateNamesContract(Contract):
    """Modules of ``containers`` import no private name (``_x``) of another package."""

    type_name = "private_names"
    containers = fields.ListField(subfield=fields.StringField())

    def check(self, graph, verbose: bool) -> ContractCheck:
        modules = [m for m in graph.modules
                   if any(m == c or m.startswith(c + ".") for c in self.containers)]
        found = private_imports(modules)
        return ContractCheck(kept=not found, metadata={"found": found})

    def render_broken_contract(self, check: ContractCheck) -> None:
        for imp in check.metadata["found"]:
            output.print_error(f"{imp.importer}:{imp.line} imports {imp.name} from "
                               f"{imp.imported}: a private name of another package; make "
                               "it public where it belongs, or move the caller")
            output.new_line()
