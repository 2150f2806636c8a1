"""Simulated-rig configs: `rig.simulated.load_sim_config` names file:line key, and the
simulator's own `serve.load_config` refuses what would stall or crash its parse."""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest

from rig.errors import ConfigError
from simulators.simrig import SimConfigError, SimRigConfig
from simulators.simrig.serve import load_config


def _write(tmp_path: Path, text: str | bytes) -> Path:
    path = tmp_path / "simrig.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def load_sim_config(path):
    from rig.simulated import load_sim_config  # new: its absence fails only its own tests

    return load_sim_config(path)


def test_a_good_file_and_none_give_the_configs(tmp_path):
    assert load_sim_config(None) == SimRigConfig()
    cfg = load_sim_config(_write(tmp_path, "force:\n  preload_n: 2.5\nintruder:\n"
                                           "  bead_diameter_m: 0.002\n"))
    assert (cfg.force.preload_n, cfg.bead_diameter_m) == (2.5, 0.002)
    assert load_sim_config(_write(tmp_path, "# nothing\n")) == SimRigConfig()


@pytest.mark.parametrize(("text", "expected"), [
    ("force:\n  mode: bridgy\n", r"simrig\.yaml:2 force\.mode: must be 'bridge' or 'voltage' "
                                 r"\(got 'bridgy'\)$"),
    ("stage: {microstep_m: fast}\n", r"simrig\.yaml:1 stage\.microstep_m: must be a number "
                                     r"\(got 'fast'\)$"),
    ("clock: {}\n", r"simrig\.yaml:1 clock: unknown key 'clock'"),
    ("packing:\n  params:\n    gamma_max: 0.5\n",
     r"simrig\.yaml:3 packing\.params\.gamma_max: gamma_max must be > 1"),
    ("lid:\n  table_points: 1000000000\n",
     r"simrig\.yaml:2 lid\.table_points: an integer in 2 \.\. 10001 \(got 1000000000\)$"),
    ("- 1\n- 2\n", r"simrig\.yaml:1: the simulated rig config must be a mapping, got a list$"),
    ("force: !!python/object/apply:os.system ['true']\n",
     r"simrig\.yaml:1 force: the tag !!python/object/apply:os\.system is not allowed"),
])
def test_errors_name_file_line_and_key(tmp_path, text, expected):
    with pytest.raises(ConfigError) as err:
        load_sim_config(_write(tmp_path, text))
    assert re.search(expected, str(err.value)), err.value


def test_a_huge_lid_table_is_refused_before_the_simulator_allocates_it():
    with pytest.raises(SimConfigError, match=r"lid\.table_points"):  # before: 8 GB of table
        SimRigConfig.from_dict({"lid": {"table_points": 10**9}})


def test_a_number_too_large_for_a_float_is_a_config_error():
    with pytest.raises(SimConfigError, match=r"packing\.params\.force_noise"):
        SimRigConfig.from_dict({"packing": {"params": {"force_noise": 10**400}}})
    with pytest.raises(SimConfigError, match=r"stage\.microstep_m"):
        SimRigConfig.from_dict({"stage": {"microstep_m": 10**400}})  # before: OverflowError


def _bomb() -> str:
    text = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
    for this, prev in zip("bcdefgh", "abcdefg", strict=True):
        text += f"{this}: &{this} [" + ",".join([f"*{prev}"] * 9) + "]\n"
    return "packing:\n  params:\n    " + text.replace("\n", "\n    ").rstrip() + "\n"


@pytest.mark.parametrize(("text", "expected"), [
    ("force: " + "[" * 20_000 + "]" * 20_000 + "\n", r"simrig\.yaml:1: nested more than 32"),
    (_bomb(), r"simrig\.yaml:\d+: more than 100000 keys and values once aliases are expanded"),
    ("# " + "x" * (1 << 20) + "\n", r"simrig\.yaml: larger than 1048576 bytes"),
    (b"force:\n  mode: caf\xe9\n", r"simrig\.yaml:2: not UTF-8 text"),
    ("force: !!python/object/apply:os.system ['true']\n", r"simrig\.yaml:1: not valid YAML"),
])
def test_the_simulators_own_loader_refuses_hostile_files_at_once(tmp_path, text, expected):
    path = _write(tmp_path, text)
    t0 = time.perf_counter()
    with pytest.raises(SimConfigError, match=expected):  # before: RecursionError, accepted
        load_config(str(path))
    assert time.perf_counter() - t0 < 1.0


def test_the_simulators_loader_refuses_a_device(tmp_path):
    with pytest.raises(SimConfigError, match="not a regular file"):
        load_config("/dev/zero")
    with pytest.raises(ConfigError, match="not a regular file"):
        load_sim_config("/dev/zero")
