"""Rig configs: the lab template refuses to load until filled in, a file that is no rig
config is named without being quoted, and `rig validate --sim` checks against the
simulated rig like `rig run --sim`."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from labrig import TEMPLATE, filled_lab_text

from rig.cli import main
from rig.config import load_rig_config
from rig.errors import ConfigError
from rig.protocol.rigload import load_rig_for_validation

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "protocols" / "demo.yaml"


def _placeholders(text: str) -> dict[int, str]:
    """Line -> dotted key of every "REPLACE: ..." value, read from the template's text."""
    out, parents = {}, []
    for number, line in enumerate(text.splitlines(), 1):
        m = re.match(r"^( *)([A-Za-z_]+):", line)
        if not m:
            continue
        depth = len(m.group(1)) // 2
        parents[depth:] = [m.group(2)]
        if '"REPLACE:' in line:
            out[number] = ".".join(parents)
    return out


def test_the_lab_template_reports_every_placeholder_at_once_and_exits_2(capsys):
    expected = _placeholders(TEMPLATE.read_text())
    assert len(expected) >= 10  # addresses, calibrations, masses
    assert main(["validate", str(DEMO), "--rig", str(TEMPLATE)]) == 2  # before: valid
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == f"invalid: the rig config {TEMPLATE} ({len(expected)} problems)"
    for (number, key), line in zip(expected.items(), lines, strict=False):
        assert re.fullmatch(rf"{re.escape(str(TEMPLATE))}:{number} {re.escape(key)}: not "
                            r"filled in \(.+\)", line), line
    assert len(lines) == len(expected) + 1


def test_a_placeholder_keeps_its_hint():
    with pytest.raises(ConfigError) as err:
        load_rig_config(TEMPLATE)
    assert re.search(r"lab\.yaml:\d+ generator\.resource: not filled in \(the generator's LAN "
                     r"address, e\.g\. TCPIP::192\.168\.1\.20::5025::SOCKET\)", str(err.value))


def test_a_protocol_naming_the_template_lists_its_placeholders(tmp_path, capsys):
    (tmp_path / "lab.yaml").write_text(TEMPLATE.read_text())
    (tmp_path / "p.yaml").write_text("protocol: p\nrig: lab.yaml\nsteps: [tare]\n")
    assert main(["validate", str(tmp_path / "p.yaml")]) == 2
    out = capsys.readouterr().out.splitlines()
    n = len(_placeholders(TEMPLATE.read_text()))
    assert out[0] == (f"{tmp_path / 'p.yaml'}:2 rig: the rig config 'lab.yaml' is not valid "
                      f"({n} problems):")
    assert all(": not filled in (" in line for line in out[1:n + 1])


def test_the_filled_in_template_validates(tmp_path, capsys):
    (tmp_path / "lab.yaml").write_text(filled_lab_text())
    assert main(["validate", str(DEMO), "--rig", str(tmp_path / "lab.yaml")]) == 0
    assert capsys.readouterr().out.rstrip().endswith("valid")


def test_validate_sim_uses_the_simulated_rigs_config(capsys):
    assert main(["validate", str(DEMO), "--sim"]) == 0  # before: no such option
    out = capsys.readouterr().out
    # the packaged library (rig/library, the protocols/ folder in a source tree)
    assert re.search(r"^rig\s+\S*(protocols|rig/library)/rigs/sim\.yaml$", out, re.M)
    assert out.rstrip().endswith("valid")


def test_validate_sim_checks_the_simulated_rigs_limits(tmp_path, capsys):
    # sim.yaml's generator gives at most 5 Vpp; no rig config: only the absolute bounds.
    path = tmp_path / "p.yaml"
    path.write_text("protocol: p\nsteps:\n  - prepare: {vibration: 8 Vpp, duration: 1 min}\n")
    assert main(["validate", str(path)]) == 0
    capsys.readouterr()
    assert main(["validate", str(path), "--sim"]) == 2
    assert "above the generator's max_drive_vpp 5 Vpp" in capsys.readouterr().out


@pytest.mark.parametrize(("text", "what"), [
    ("root:$6$saltsalt$hashhash:19000:0:99999:7:::\n", "it has no 'rig:' key"),
    ("- secret-one\n- secret-two\n", "the file holds a list"),
    ("just a secret text\n", "the file holds a text"),
    ("", "the file is empty"),
    ("rig: x\n'user:$6$secret:1::': 1\n", "a key that is no section name"),
    ("protocol: secret-protocol\nsteps: [tare]\n", "it looks like a protocol"),
])
def test_a_file_that_is_no_rig_config_is_named_not_quoted(tmp_path, text, what):
    path = tmp_path / "notrig.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_rig_config(path)
    message = str(err.value)
    assert re.match(rf"{re.escape(str(path))}:\d+: not a rig config", message), message
    assert what in message
    assert "secret" not in message and "$6$" not in message


def test_an_endpoints_file_nested_too_deep_is_a_config_error(tmp_path):
    (tmp_path / "ports.json").write_text("[" * 100_000 + "]" * 100_000)
    path = tmp_path / "rig.yaml"
    path.write_text("rig: r\nendpoints: ports.json\nstage: {port: '${stage}'}\n")
    with pytest.raises(ConfigError, match=r"rig\.yaml:2 endpoints: .*ports\.json is not valid "
                                          r"JSON: nested too deep"):
        load_rig_config(path)  # before: RecursionError


def test_an_endpoints_file_that_is_a_device_is_refused(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text("rig: r\nendpoints: /dev/zero\nstage: {port: '${stage}'}\n")
    with pytest.raises(ConfigError, match=r"rig\.yaml:2 endpoints: cannot read the endpoints "
                                          r"file /dev/zero: not a regular file"):
        load_rig_config(path)  # before: read /dev/zero until memory ran out


def test_an_integer_too_large_for_a_float_is_a_config_error(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text(f"rig: r\nstage: {{port: /dev/ttyUSB0, microstep_m: {10**400}}}\n")
    with pytest.raises(ConfigError, match=r"rig\.yaml:2 stage\.microstep_m: the integer .* "
                                          r"does not fit in 64 bits"):
        load_rig_config(path)  # before: OverflowError from math.isfinite


def test_a_nul_in_a_rig_path_is_a_config_error(tmp_path, capsys):
    path = tmp_path / "p.yaml"
    path.write_text('protocol: p\nrig: "lab\\0.yaml"\nsteps: [tare]\n')
    assert main(["validate", str(path)]) == 2  # before: ValueError: embedded null byte
    assert "cannot read: a path cannot hold a NUL character" in capsys.readouterr().out


def test_dummy_endpoints_survive_a_name_used_as_leaf_and_parent(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text("rig: r\nendpoints: missing.json\ngenerator: {resource: '${a}'}\n"
                    "stage: {port: '${a.b}'}\n")
    with pytest.raises(ConfigError):  # before: AttributeError on str.setdefault
        load_rig_for_validation(path)
