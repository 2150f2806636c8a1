"""The instrument roles (drivers.roles), the model registry (drivers.registry) and the
simulated rig's registry of generator models: how a rig config's ``model:`` becomes a
driver, checked against its role, and a simulator."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest

from drivers import registry
from drivers.daq import NiDaq
from drivers.fgen33500 import Generator33500, GeneratorConfig
from drivers.roles import (
    ROLES,
    Daq,
    SafeReport,
    TranslationStage,
    VibrationSource,
    members,
    missing,
)
from drivers.sdg import SdgConfig, SiglentSdg
from drivers.zaber import ZaberStage
from rig.config import load_rig_config
from rig.errors import ConfigError
from simulators.simrig import SimulatedRig
from simulators.simrig.config import SimConfigError
from simulators.simrig.models import DEFAULT_GENERATOR, simulated_generators
from tests.rigtexts import MINIMAL_RIG, PORTS

RIGS = Path(__file__).resolve().parents[1] / "protocols" / "rigs"

MINIMAL = MINIMAL_RIG.split("cell:")[0]  # no cell section


def _write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "ports.json").write_text(json.dumps(PORTS))
    path = tmp_path / "rig.yaml"
    path.write_text(text)
    return path


# ---- one safe-state answer ---------------------------------------------------------------
def test_a_safe_report_has_no_truth_value_and_says_what_was_confirmed():
    ok = SafeReport("stage", True, "stop acknowledged")
    bad = SafeReport("generator", False, "outputs off not confirmed (LinkDown: gone)")
    assert ok.line() == "stage: safe (confirmed): stop acknowledged"
    assert bad.line().startswith("generator: NOT confirmed safe: outputs off not confirmed")
    with pytest.raises(TypeError, match="confirmed"):
        bool(ok)  # "it answered" is never taken for "it is safe"


def test_every_driver_answers_its_safe_state_with_a_safe_report_when_nothing_answers():
    """Drivers never contacted and pointed at closed ports: each says it could not."""
    gen = Generator33500(GeneratorConfig(resource="TCPIP::127.0.0.1::9::SOCKET", timeout=0.2))
    sdg = SiglentSdg(SdgConfig(resource="TCPIP::127.0.0.1::9::SOCKET", timeout=0.2))
    for driver in (gen, sdg):
        report = driver.safe_state()
        assert isinstance(report, SafeReport) and report.confirmed is False
        assert report.instrument == "generator" and "not confirmed" in report.detail


# ---- the roles ----------------------------------------------------------------------------
def test_each_driver_fills_its_role_as_the_registry_builds_it(tmp_path):
    """Built from the rig config as a run builds them (nothing is contacted)."""
    cfg = load_rig_config(_write(tmp_path, MINIMAL))
    sdg = SdgConfig(resource=PORTS["fgen"])
    built = [registry.open_driver(r, cfg.model(r), getattr(cfg, r)) for r in ROLES]
    built.append(registry.open_driver("generator", "siglent-sdg", sdg))
    assert [type(d) for d in built] == [Generator33500, ZaberStage, NiDaq, SiglentSdg]
    for driver, role in zip(built, [*ROLES.values(), VibrationSource], strict=True):
        assert missing(driver, role) == []
        if role is not Daq:  # a Daq's isinstance would read actual_rate (see Daq)
            assert isinstance(driver, role)


def test_a_role_lists_its_methods_properties_and_attributes():
    assert {"configure", "set_drive", "output", "outputs", "safe_state"} <= set(
        members(VibrationSource))
    assert {"actual_rate", "tare_n", "read_block", "tare"} <= set(members(Daq))
    assert "move_by" in members(TranslationStage)


def test_missing_names_what_a_driver_lacks_and_methods_that_are_not_callable():
    class HalfGenerator:
        configure = set_drive = output = identity = settings = close = (lambda self: None)
        outputs = 5  # not a method

    assert missing(HalfGenerator(), VibrationSource) == ["outputs", "safe_state"]


# ---- the registry ----------------------------------------------------------------------------
def test_a_section_without_model_is_the_rig_s_original_instrument(tmp_path):
    cfg = load_rig_config(_write(tmp_path, MINIMAL))
    assert cfg.models == {"generator": "keysight-33500b", "stage": "zaber-ascii",
                          "daq": "ni-daqmx"}
    assert isinstance(cfg.generator, GeneratorConfig)
    assert cfg.model("generator") == registry.DEFAULTS["generator"]


def test_model_picks_the_config_class_and_is_not_passed_to_it(tmp_path):
    text = MINIMAL.replace("  resource: ${fgen}\n", "  model: siglent-sdg\n  resource: ${fgen}\n"
                           "  output_load: HZ\n")
    cfg = load_rig_config(_write(tmp_path, text))
    assert cfg.model("generator") == "siglent-sdg" and isinstance(cfg.generator, SdgConfig)
    assert cfg.generator.resource == PORTS["fgen"]


@pytest.mark.parametrize("value", ["rigol-dg1000z", "7", "[a, b]"])
def test_an_unknown_model_names_file_line_value_and_the_known_models(tmp_path, value):
    text = MINIMAL.replace("  resource: ${fgen}\n", f"  resource: ${{fgen}}\n  model: {value}\n")
    with pytest.raises(ConfigError) as info:
        load_rig_config(_write(tmp_path, text))
    message = str(info.value)
    assert re.match(r".*rig\.yaml:5 generator\.model: unknown generator model ", message)
    assert "known models: keysight-33500b, siglent-sdg" in message
    if value == "rigol-dg1000z":
        assert "'rigol-dg1000z'" in message


def test_a_model_of_another_role_is_unknown_to_this_one(tmp_path):
    text = MINIMAL.replace("  port: ${stage}\n", "  model: ni-daqmx\n  port: ${stage}\n")
    with pytest.raises(ConfigError, match=r"rig\.yaml:6 stage\.model: unknown stage model "
                                          r"'ni-daqmx'; known models: zaber-ascii"):
        load_rig_config(_write(tmp_path, text))


def test_a_key_of_another_model_is_named_at_its_line(tmp_path):
    text = MINIMAL.replace("  resource: ${fgen}\n", "  model: siglent-sdg\n  resource: ${fgen}\n"
                           "  voltage_limit_high: 5.0\n")
    with pytest.raises(ConfigError, match=r"rig\.yaml:6 generator\.voltage_limit_high: "
                                          r"unknown key of a siglent-sdg generator"):
        load_rig_config(_write(tmp_path, text))


def test_a_driver_that_does_not_fill_its_role_is_refused_when_the_rig_is_opened(
        tmp_path, monkeypatch):
    from rig.engine.session import open_instruments

    class Mute:  # a generator that cannot be asked anything
        def __init__(self, config):
            self.config = config

        def configure(self):
            return None

    half = registry.Model("mute-1", "generator", GeneratorConfig.from_dict, Mute, "a test")
    monkeypatch.setattr(registry, "MODELS", (*registry.MODELS, half))
    text = MINIMAL.replace("  resource: ${fgen}\n", "  model: mute-1\n  resource: ${fgen}\n")
    cfg = load_rig_config(_write(tmp_path, text))
    with pytest.raises(ConfigError) as info, open_instruments(cfg):
        pass
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'rig.yaml'}: the generator model 'mute-1' ")
    assert "does not fill the VibrationSource role: it has no close, identity, output, " \
           "outputs, safe_state, set_drive, settings" in message


def test_the_snapshot_daq_is_the_daq_s_companion_with_its_own_task_names(tmp_path):
    cfg = load_rig_config(_write(tmp_path, MINIMAL))
    assert registry.companion_config("daq", "ni-daqmx", cfg.daq) is None  # no accelerometer
    with_accel = dataclasses.replace(cfg.daq, accel=cfg.daq.force)
    snap = registry.companion_config("daq", "ni-daqmx", with_accel)
    assert snap.task_prefix == "sonorig-snap" and snap.accel is not None
    assert registry.companion_config("generator", "siglent-sdg", cfg.generator) is None


def test_every_role_has_a_default_model_and_every_model_a_known_role():
    assert set(registry.DEFAULTS) == set(ROLES)
    assert {m.role for m in registry.MODELS} == set(ROLES)
    names = [m.name for m in registry.MODELS]
    assert len(names) == len(set(names))
    assert all(registry.DEFAULTS[r] in registry.known(r) for r in ROLES)


# ---- the simulated rig's registry meets the drivers' by the model's name ----------------
def test_every_simulated_generator_is_a_model_the_drivers_know():
    assert set(simulated_generators()) <= set(registry.known("generator"))
    assert DEFAULT_GENERATOR == registry.DEFAULTS["generator"]


def test_a_generator_model_without_a_simulator_is_named_with_the_simulated_ones():
    with pytest.raises(SimConfigError, match=r"generator model 'rigol' has no simulator; "
                                             r"simulated models: keysight-33500b, siglent-sdg"):
        SimulatedRig(generator="rigol")


@pytest.mark.parametrize("rig_file", ["sim.yaml", "sim-sdg.yaml", "lab.yaml"])
def test_the_shipped_rig_configs_name_every_model(rig_file):
    text = (RIGS / rig_file).read_text()
    for model in ("zaber-ascii", "ni-daqmx"):
        assert f"model: {model}" in text
    assert re.search(r"model: (keysight-33500b|siglent-sdg)", text)
