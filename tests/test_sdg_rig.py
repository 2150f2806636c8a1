"""The rig with a Siglent SDG as its piezo drive, end to end on the simulated rig:
protocols/rigs/sim-sdg.yaml, ``rig run demo --sim --rig ...`` to a report, its faults
and its resume."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import pytest
from enginekit import FAST, protocol, run

from rig.cli import main
from rig.protocol.rigload import load_rig_for_validation
from rig.storage import Journal

RIGS = Path(__file__).resolve().parents[1] / "protocols" / "rigs"
SIM_SDG = RIGS / "sim-sdg.yaml"


def sdg_protocol(tmp_path: Path, policy: str = "default: abort") -> Path:
    return protocol(tmp_path, FAST.format(rig=SIM_SDG, policy=policy))


def test_the_sdg_rig_is_the_simulated_rig_with_another_generator():
    sim, _ = load_rig_for_validation(RIGS / "sim.yaml")
    sdg, _ = load_rig_for_validation(SIM_SDG)
    assert (sdg.stage, sdg.daq, sdg.cell) == (sim.stage, sim.daq, sim.cell)
    assert (sim.model("generator"), sdg.model("generator")) == ("keysight-33500b",
                                                                "siglent-sdg")
    assert sdg.generator.max_drive_vpp == sim.generator.max_drive_vpp
    assert sdg.generator.frequency == sim.generator.frequency
    assert sdg.generator.antiphase == sim.generator.antiphase == "phase"


def test_the_library_ships_the_sdg_rig():
    from rig.protocol.rigload import LIBRARY

    assert (LIBRARY / "rigs" / "sim-sdg.yaml").read_text() == SIM_SDG.read_text()


def test_rig_run_demo_on_the_sdg_finishes_done_with_a_report(tmp_path, capsys):
    out = tmp_path / "runs"
    assert main(["run", "demo", "--sim", "--rig", str(SIM_SDG), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "done: every unit ran (done 14" in printed
    (run_file,) = out.glob("demo-*.h5")
    with h5py.File(run_file, "r") as f:
        gen = dict(f["/entry/instrument/generator"].attrs)
        events = [m.decode() for m in f["/entry/events/message"][:]]
        rig_text = f["/entry/instrument/rig_config/data"][()].decode()
    assert (gen["vendor"], gen["model"]) == ("Siglent Technologies", "SDG2042X")
    assert "model: siglent-sdg" in rig_text
    assert any("drive 5 Vpp (100% of the maximum) at 400 Hz (read back: outputs ON, 5 Vpp"
               in m for m in events)
    assert events[-1].startswith("rig safe, each instrument confirmed: generator outputs off")
    report = tmp_path / "report"
    assert main(["report", str(run_file), "--out", str(report)]) == 0
    assert (report / "report.html").stat().st_size > 10_000
    assert len((report / "units.csv").read_text().splitlines()) > 4


def test_the_engine_drives_the_simulated_sdg_and_leaves_it_safe(tmp_path):
    seen: dict[str, object] = {}

    def look(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message and "vib100pct" in message:
            seen["on"] = [sim.fgen.channel_state(n) for n in (1, 2)]
            seen["model"] = sim.generator_model

    res = run(sdg_protocol(tmp_path), on_event=look, rig_config=SIM_SDG)
    assert res.outcome.status == "done", res.outcome.reason
    assert seen["model"] == "siglent-sdg"
    one, two = seen["on"]
    assert one.output_on and two.output_on and one.function == "SQUARE"
    assert (one.phase_deg, two.phase_deg, one.amplitude_vpp) == (0.0, 180.0, 5.0)
    assert res.world.safe and not res.world.generator.any_on


def test_a_lost_sdg_link_suspends_then_the_unit_runs_again(tmp_path):
    state = {"dropped": False}

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message and not state["dropped"]:
            state["dropped"] = True
            sim.drop_generator_link()
        elif kind == "suspended":
            sim.restore_generator_link()

    res = run(sdg_protocol(tmp_path, "link_lost: suspend, default: abort"), on_event=inject,
              rig_config=SIM_SDG)
    assert res.outcome.status == "done", res.outcome.reason
    assert res.outcome.counts["suspensions"] == 1
    kinds = res.kinds()
    assert kinds.index("suspended") < kinds.index("recovered")


def test_an_sdg_switched_off_by_hand_is_seen_by_the_run(tmp_path):
    done = []

    def inject(sim, engine, kind, message, data):
        if kind == "drive" and data.get("output_on") == 1 and not done:
            done.append(message)
            sim.fgen.instrument.execute("C1:OUTP OFF;:C2:OUTP OFF")  # at the front panel

    res = run(sdg_protocol(tmp_path, "default: abort"), on_event=inject, rig_config=SIM_SDG)
    assert done and res.outcome.status == "faulted", res.outcome.reason
    assert "the generator reads outputs off" in res.outcome.reason
    assert "switched or reset by hand" in res.outcome.reason


def test_an_interrupted_sdg_run_resumes_on_the_sdg(tmp_path):
    path = sdg_protocol(tmp_path)

    def stop(sim, engine, kind, message, data):
        if kind == "unit_start" and message.startswith("u0003"):
            engine.request_abort("SIGINT received")

    first = run(path, on_event=stop, rig_config=SIM_SDG)
    assert first.outcome.status == "interrupted"
    assert main(["resume", str(first.paths.run_file)]) == 0
    records = Journal(first.paths.journal).records()
    resumed = [r for r in records if r.get("event") == "run_resumed"]
    assert len(resumed) == 1 and resumed[0]["rig"] == str(SIM_SDG.resolve())
    assert records[-1]["event"] == "run_end" and records[-1]["status"] == "done"


def test_with_sim_the_rig_must_be_a_simulated_rig_s(tmp_path, capsys):
    from labrig import filled_lab_path

    code = main(["run", "demo", "--sim", "--rig", str(filled_lab_path()), "--out",
                 str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert code == 2 and "not a simulated rig's config" in err and "lab.yaml" in err
    assert not (tmp_path / "runs").exists()


def test_rig_names_a_rig_config_of_the_library_by_name(tmp_path, capsys):
    """``--rig sim-sdg`` is the packaged sim-sdg.yaml (it validates, then the missing
    --sim-config stops the run before anything starts); an unknown name is a file."""
    args = ["run", "demo", "--sim", "--sim-config", str(tmp_path / "none.yaml"), "--out",
            str(tmp_path / "runs")]
    assert main([*args, "--rig", "sim-sdg"]) == 2
    assert "none.yaml" in capsys.readouterr().err
    assert main([*args, "--rig", "no-such-rig"]) == 2
    assert "no-such-rig: cannot read" in capsys.readouterr().err


def test_the_sdg_rig_without_sim_says_to_add_it(tmp_path, capsys):
    endpoints = RIGS / "sim-endpoints.json"
    if endpoints.exists():
        pytest.skip("a `rig sim serve` is writing the endpoints file")
    code = main(["run", "demo", "--rig", str(SIM_SDG), "--out", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert code == 2 and "add --sim" in err


def test_rig_sim_serve_serves_the_sdg(tmp_path):
    import signal
    import subprocess
    import sys

    ports = tmp_path / "ports.json"
    proc = subprocess.Popen([sys.executable, "-m", "rig.cli", "sim", "serve", "--generator",
                             "siglent-sdg", "--ports-file", str(ports)],
                            stdout=subprocess.PIPE, text=True)
    try:
        endpoints = json.loads(proc.stdout.readline())
        from drivers.sdg import SdgConfig, SiglentSdg

        with SiglentSdg(SdgConfig(resource=endpoints["fgen"])) as gen:
            assert gen.identity().vendor == "Siglent Technologies"
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
