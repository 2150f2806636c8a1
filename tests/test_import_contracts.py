"""The private-names contract (tests/importcontracts.py) flags what it should, and the
layers of pyproject.toml hold on the tree (the same check `lint-imports` makes in CI)."""

from __future__ import annotations

import importlib
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.importcontracts import private_imports

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture()
def tree(tmp_path, monkeypatch):
    def write(rel: str, text: str) -> None:
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))

    for pkg in ("toppkg", "toppkg/sub", "toppkg/other"):
        write(f"{pkg}/__init__.py", "")
    write("toppkg/helpers.py", "def _private(): pass\ndef public(): pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    # Another test's toppkg (another tmp dir) must not answer for this one's.
    for name in [m for m in sys.modules if m == "toppkg" or m.startswith("toppkg.")]:
        monkeypatch.delitem(sys.modules, name)
    importlib.invalidate_caches()
    yield write
    for name in [m for m in sys.modules if m == "toppkg" or m.startswith("toppkg.")]:
        del sys.modules[name]


def test_a_private_name_of_another_package_is_flagged(tree):
    tree("toppkg/sub/user.py", """
        def f():
            from toppkg.helpers import public, _private  # inside a function, too
    """)
    (found,) = private_imports(["toppkg.sub.user"])
    assert (found.importer, found.imported, found.name, found.line) == (
        "toppkg.sub.user", "toppkg.helpers", "_private", 3)


def test_siblings_share_privates_and_dunders_are_not_private(tree):
    tree("toppkg/sibling.py", "from toppkg.helpers import _private\nfrom toppkg import __doc__\n")
    tree("toppkg/other/mod.py", "import toppkg._hidden.x\n")
    assert private_imports(["toppkg.sibling"]) == []
    (found,) = private_imports(["toppkg.other.mod"])
    assert found.name == "_hidden"


def test_the_layers_hold_on_this_tree():
    linter = Path(sys.executable).with_name("lint-imports")
    if not linter.exists():
        pytest.skip("import-linter is not installed (pip install -e '.[test]')")
    done = subprocess.run([str(linter), "--no-cache"], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:]
