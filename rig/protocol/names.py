"""Names that end up in file names, unit ids and HDF5 group names.

The protocol's name makes the run file's name (``<name>-<stamp>.h5`` in ``--out``), so
it must be one plain file name: no separator, no ``..``, nothing hidden. A step's or a
sweep's name goes into unit ids, labels and HDF5 groups: printable text on one line.
"""

from __future__ import annotations

import re
import unicodedata

from rig.vocabulary.bounds import MAX_NAME_CHARS

_FILE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]*")
_STEP_NAME = re.compile(r"[\w .,:()+-]*[A-Za-z0-9][\w .,:()+-]*")


def protocol_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a protocol (and its run files), or None."""
    if len(name) > MAX_NAME_CHARS:
        return f"a protocol name has at most {MAX_NAME_CHARS} characters, got {len(name)}"
    if not _FILE_NAME.fullmatch(name) or ".." in name:
        return ("a protocol name is one file name: letters, digits, '.', '_' and '-', not "
                "starting with '.' or '-' and without '..' (e.g. 'paper-wire')")
    return None


def step_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a step or a sweep, or None."""
    if len(name) > MAX_NAME_CHARS:
        return f"a name has at most {MAX_NAME_CHARS} characters, got {len(name)}"
    if any(unicodedata.category(c).startswith("C") for c in name):
        return "a name cannot hold control or invisible characters"
    if not _STEP_NAME.fullmatch(name) or ".." in name or name.startswith("."):
        return ("a name is letters, digits, spaces and . , : ( ) + _ -, with at least one "
                "letter or digit, without '/' or '..' (e.g. 'bead 2 mm')")
    return None
