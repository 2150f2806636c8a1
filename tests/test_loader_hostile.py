"""`rig validate` on hostile files: each measured failure answers exit 2, `file:line`, fast.

The cases that hung or ate memory before the hardening run in a child process with a
time-out and a memory limit, so that a regression fails here instead of stalling the
suite; the others go through ``rig.cli.main`` in this process.
"""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rig.cli import main
from rig.errors import ConfigError
from rig.protocol import load_protocol

HEAD = "protocol: hostile\nsteps:\n  - tare\n"
FAST_S = 10.0  # catches a hang (the bugs were 30 s and forever); answers take ms, not a timed goal


def _bomb(levels: int = 9) -> str:
    text = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
    for this, prev in zip("bcdefghijk"[:levels - 1], "abcdefghij", strict=False):
        text += f"{this}: &{this} [" + ",".join([f"*{prev}"] * 9) + "]\n"
    return text


def _child(args: list[str], timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
    """`rig ARGS` in a child limited to 1.5 GB and ``timeout`` seconds."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (1_500_000_000, 1_500_000_000))

    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    return subprocess.run([sys.executable, "-m", "rig.cli", *args], capture_output=True,
                          text=True, timeout=timeout, preexec_fn=limit, env=env)


def _validate(path: Path | str, capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str]:
    t0 = time.perf_counter()
    code = main(["validate", str(path), *extra])
    assert time.perf_counter() - t0 < FAST_S
    return code, capsys.readouterr().out


@pytest.mark.parametrize(("name", "text", "expected"), [
    ("alias-bomb", HEAD + "description:\n  " + _bomb().replace("\n", "\n  ").rstrip() + "\n",
     r":\d+ description\.\S+: more than 100000 keys and values \(aliases expanded\)"),
    ("unit-bomb", "protocol: hostile\nsteps:\n  - wait: {duration: 9**9**9 s}\n",
     r":3 steps\[0\]\.wait\.duration: cannot read '9\*\*9\*\*9 s' as a quantity"),
    ("repeats", "protocol: hostile\nsteps:\n  - sweep:\n      over: {velocity: [1 mm/s]}\n"
     "      repeats: 1000000000\n      each:\n        - pull: {distance: 1 mm, vibration: 0 %}\n",
     r":5 steps\[0\]\.sweep\.repeats: must be an integer <= 10000, got 1000000000"),
    ("frequencies", "protocol: hostile\nsteps:\n  - frequency_response: {frequencies: "
     "{from: 1 Hz, to: 1000 Hz, step: 1e-9 Hz}}\n",
     r":3 steps\[0\]\.frequency_response\.frequencies: .* makes 9\.99e\+11 frequencies, "
     r"more than the 10000"),
    ("points", "protocol: hostile\nsteps:\n  - frequency_response: {frequencies: "
     "{from: 1 Hz, to: 1000 Hz, points: 1000000000000}}\n",
     r":3 steps\[0\]\.frequency_response\.frequencies\.points: must be an integer <= 10000"),
])
def test_what_hung_or_exhausted_memory_is_refused_at_once(tmp_path, capsys, name, text,
                                                          expected):
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    child = _child(["validate", str(path)])  # before: killed at 30 s, or out of memory
    assert child.returncode == 2, child.stdout + child.stderr
    assert "Traceback" not in child.stderr
    assert f"invalid: {path} (1 problem)" in child.stdout
    code, out = _validate(path, capsys)  # now safe to time in this process
    assert code == 2
    assert re.search(rf"^{re.escape(str(path))}{expected}", out, re.M), out


def test_a_pipe_given_as_the_rig_config_does_not_block(tmp_path):
    fifo = tmp_path / "rig.fifo"
    os.mkfifo(fifo)
    (tmp_path / "p.yaml").write_text(f"protocol: p\nrig: {fifo}\nsteps: [tare]\n")
    child = _child(["validate", str(tmp_path / "p.yaml")], timeout=20)  # before: blocked
    assert child.returncode == 2
    assert f"{fifo}: not a regular file" in child.stdout


def test_bytes_that_are_not_utf8_are_named_by_their_line(tmp_path, capsys):
    path = tmp_path / "latin1.yaml"
    path.write_bytes((HEAD + "description: caf\xe9\n").encode("latin-1"))
    code, out = _validate(path, capsys)
    assert code == 2  # before: a UnicodeDecodeError traceback
    assert out.startswith(f"{path}:4: not UTF-8 text (byte 0xe9 at column 17)")


def test_deep_nesting_is_refused_before_it_is_composed(tmp_path, capsys):
    path = tmp_path / "deep.yaml"
    path.write_text(HEAD + "description: " + "[" * 50_000 + "]" * 50_000 + "\n")
    code, out = _validate(path, capsys)
    assert code == 2  # before: RecursionError
    assert re.match(rf"{path}:4 description(\[0\])+.*: nested more than 32 levels deep", out)


@pytest.mark.parametrize(("value", "tag"), [
    ("!!python/object/apply:os.system {args: ['true']}", "!!python/object/apply:os.system"),
    ("!!python/object/apply:os.system ['true']", "!!python/object/apply:os.system"),
    ("!!binary aGVsbG8=", "!!binary"), ("!!set {a, b}", "!!set"), ("!custom x", "!custom"),
    ("!!timestamp 2001-12-14", "!!timestamp"),
])
def test_tags_beyond_the_yaml_core_are_named_with_their_line(tmp_path, capsys, value, tag):
    path = tmp_path / "tag.yaml"
    path.write_text(HEAD + f"description: {value}\n")
    code, out = _validate(path, capsys)
    assert code == 2  # before: the mapping form and !!binary/!!set/!!timestamp validated
    assert out.startswith(f"{path}:4 description: the tag {tag} is not allowed")


def test_a_rig_pointing_at_a_secret_file_never_quotes_it(tmp_path, capsys):
    secret = tmp_path / "shadow"
    secret.write_text("root:$6$saltsalt$hashhash:19000:0:99999:7:::\n"
                      "daemon:*:19000:0:99999:7:::\n")
    path = tmp_path / "p.yaml"
    path.write_text(f"protocol: p\nrig: {secret}\nsteps: [tare]\n")
    for args in ([str(path)], [str(path), "--rig", str(secret)]):
        code, out = _validate(args[0], capsys, *args[1:])
        assert code == 2
        assert f"{secret}:1: not a rig config" in out
        assert not any(s in out for s in ("saltsalt", "hashhash", "root:", "19000", "daemon"))


def test_a_protocol_name_cannot_leave_the_out_dir(tmp_path, capsys):
    for name in ("../x", "a/b", ".hidden", "..", "-rf", "x" * 65, "tab\there"):
        path = tmp_path / "name.yaml"
        path.write_text(f"protocol: {name!r}\nsteps: [tare]\n".replace("'", '"'))
        code, out = _validate(path, capsys)
        assert code == 2, name  # before: '../x' validated, and named the run file
        assert out.startswith(f"{path}:1 protocol: "), out
    path.write_text("protocol: paper-wire_2.v3\nsteps: [tare]\n")
    assert main(["validate", str(path)]) == 0


def test_step_names_are_checked_with_line_and_value(tmp_path, capsys):
    path = tmp_path / "names.yaml"
    path.write_text("protocol: p\nsteps:\n  - tare: {name: ok name (1)}\n"
                    "  - tare: {name: ../../etc}\n  - tare: {name: \"a\\u202eb\"}\n")
    code, out = _validate(path, capsys)
    assert code == 2
    assert f"{path}:4 steps[1].tare.name: " in out and "'../../etc'" in out
    assert f"{path}:5 steps[2].tare.name: a name cannot hold control or invisible" in out
    assert "steps[0]" not in out


def test_a_seed_too_big_for_hdf5_does_not_validate(tmp_path, capsys):
    path = tmp_path / "seed.yaml"
    path.write_text(HEAD + f"seed: {2**63}\n")
    code, out = _validate(path, capsys)
    assert code == 2  # before: valid, and the run crashed storing it
    assert out.startswith(f"{path}:4 seed: ")
    path.write_text("protocol: p\nsteps:\n  - sweep:\n      over: {velocity: [1 mm/s]}\n"
                    f"      seed: {2**63 - 1}\n      order: shuffled\n"
                    "      each: [{pull: {distance: 1 mm, vibration: 0 %}}]\n")
    assert main(["validate", str(path)]) == 0  # the largest int64 is fine
    capsys.readouterr()
    assert main(["validate", str(path), "--seed", str(2**63)]) == 2
    assert f"--seed {2**63}: a seed is an integer in 0 .. {2**63 - 1}" in capsys.readouterr().out


@pytest.mark.parametrize("seed", [2**63, -1, 10**30])
def test_load_protocol_refuses_a_seed_out_of_range_naming_the_option(seed):
    path = Path(__file__).resolve().parents[1] / "protocols" / "demo.yaml"
    with pytest.raises(ConfigError, match=r"^--seed "):
        load_protocol(path, seed=seed)
    assert load_protocol(path, seed=2**63 - 1).seed == 2**63 - 1


def test_a_huge_list_of_problems_is_cut_with_the_count(tmp_path, capsys):
    path = tmp_path / "many.yaml"
    velocities = ", ".join(f"{9 + i} mm/s" for i in range(5000))  # all too fast
    path.write_text("protocol: p\nsteps:\n  - sweep:\n      over: {velocity: "
                    f"[{velocities}]}}\n      each: [{{pull: {{distance: 1 mm, "
                    "vibration: 0 %}}]\n")
    code, out = _validate(path, capsys)
    lines = out.splitlines()
    assert code == 2 and len(lines) == 102
    assert lines[-2] == f"{path}: ... and 4900 more problems"
    assert lines[-1] == f"invalid: {path} (5000 problems)"
