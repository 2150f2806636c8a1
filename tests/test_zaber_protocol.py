"""Zaber ASCII framing: checksums, exact command bytes of the driver, config parsing."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.zaber import StageConfig, ZaberStage, format_command, parse_reply
from drivers.zaber import lrc as driver_lrc
from rig.errors import ConfigError, InstrumentRefused, StageNotHomed
from simulators.zaber import lrc as sim_lrc
from simulators.zaber.protocol import BadFrame, format_reply, parse_command

M = 0.047625e-6


class ScriptedPort:
    """A serial port that checks each written line against a script and plays replies."""

    def __init__(self, script: list[tuple[bytes, list[bytes]]]) -> None:
        self.script = list(script)
        self.written: list[bytes] = []
        self._pending: list[bytes] = []
        self.closed = False

    def write(self, data: bytes) -> int:
        self.written.append(data)
        expected, replies = self.script.pop(0)
        assert data == expected
        self._pending = list(replies)
        return len(data)

    def readline(self) -> bytes:
        return self._pending.pop(0) if self._pending else b""

    def reset_input_buffer(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True


def stage_with(script: list[tuple[bytes, list[bytes]]]) -> tuple[ZaberStage, ScriptedPort]:
    port = ScriptedPort(script)
    cfg = StageConfig(port="loop://", reply_timeout_s=0.05)
    return ZaberStage(cfg, serial_factory=lambda *a, **k: port), port


@pytest.mark.parametrize("lrc", [driver_lrc, sim_lrc])
def test_checksum_matches_the_reference_examples(lrc: Callable[[str], str]) -> None:
    assert lrc("1 1 00 get pos") == "2C"
    assert lrc("0 0 01") == "FF"


def test_transcript_home_velocity_position_warnings() -> None:
    stage, port = stage_with(
        [
            (b"/1 1 00 home:35\n", [b"@01 1 00 OK BUSY WR 0:98\r\n"]),
            (b"/1 1 01 move vel 34:38\n", [b"@01 1 01 OK BUSY -- 0:E6\r\n"]),
            (b"/1 1 02 get pos:2A\n", [b"@01 1 02 OK BUSY -- 1234:4B\r\n"]),
            (b"/1 1 03 warnings clear:4B\n", [b"@01 1 03 OK IDLE NI 02 NI WR:1A\r\n"]),
        ]
    )
    stage.home()
    v = stage.move_velocity(1e-6)
    assert v == pytest.approx(34 * M / 1.6384, rel=1e-12)
    assert abs(v - 1e-6) / 1e-6 == pytest.approx(0.0117, abs=5e-4)  # the 1.2 % of the manual
    assert stage.position() == pytest.approx(1234 * M)
    assert stage.clear_warnings() == {"NI", "WR"}
    assert port.script == []


def test_status_poll_is_an_empty_command() -> None:
    reply = format_reply(1, 1, 0, True, False, "--", "0", checksummed=True).encode()
    stage, _ = stage_with([(b"/1 1 00:FE\n", [reply])])
    assert stage.is_busy() is False


def test_replies_with_wrong_id_checksum_or_address_are_discarded() -> None:
    good = format_reply(1, 1, 0, True, False, "--", "77", checksummed=True).encode()
    stage, _ = stage_with(
        [
            (
                b"/1 1 00 get pos:2C\n",
                [
                    format_reply(1, 1, 99, True, False, "--", "11", checksummed=True).encode(),
                    good.replace(b"77", b"78"),  # checksum no longer matches
                    format_reply(2, 1, 0, True, False, "--", "22", checksummed=True).encode(),
                    b"#01 1 00 an info line:00\r\n",
                    b"!01 1 IDLE --\r\n",
                    good,
                ],
            )
        ]
    )
    assert stage.position() == pytest.approx(77 * M)
    assert stage.alerts == ["!01 1 IDLE --"]


def test_message_ids_wrap_after_99() -> None:
    script = []
    for i in range(102):
        cmd = format_command(1, 1, i % 100, "get pos")
        script.append((cmd, [format_reply(1, 1, i % 100, True, False, "--", "5",
                                          checksummed=True).encode()]))
    stage, port = stage_with(script)
    for _ in range(102):
        stage.position()
    assert port.written[100].startswith(b"/1 1 00 ")
    assert port.written[101].startswith(b"/1 1 01 ")


def test_rejection_names_command_and_reason() -> None:
    stage, _ = stage_with(
        [(b"/1 1 00 move vel 34:39\n", [b"@01 1 00 RJ IDLE -- BADDATA:" +
                                        sim_lrc("01 1 00 RJ IDLE -- BADDATA").encode() + b"\r\n"])]
    )
    with pytest.raises(InstrumentRefused, match=r"move vel 34.*BADDATA"):
        stage.move_velocity(1e-6)


def test_absolute_move_needs_a_reference() -> None:
    def ok(i: int, data: str, flag: str = "WR") -> list[bytes]:
        return [format_reply(1, 1, i, True, False, flag, data, checksummed=True).encode()]

    stage, port = stage_with(
        [
            (format_command(1, 1, 0, "get limit.min"), ok(0, "0")),
            (format_command(1, 1, 1, "get limit.max"), ok(1, "2099738")),
            (format_command(1, 1, 2, "warnings"), ok(2, "01 WR")),
        ]
    )
    with pytest.raises(StageNotHomed, match="home"):
        stage.move_to(0.01)
    assert not any(b"move" in w for w in port.written)


def test_link_errors_reconnect_once() -> None:
    reply = format_reply(1, 1, 1, True, False, "--", "9", checksummed=True).encode()
    ports = [ScriptedPort([(format_command(1, 1, 0, "get pos"), [])]),
             ScriptedPort([(format_command(1, 1, 1, "get pos"), [reply])])]
    opened: list[ScriptedPort] = []

    def factory(*args: object, **kwargs: object) -> ScriptedPort:
        opened.append(ports.pop(0))
        return opened[-1]

    stage = ZaberStage(StageConfig(port="loop://", reply_timeout_s=0.05), serial_factory=factory)
    assert stage.position() == pytest.approx(9 * M)
    assert len(opened) == 2 and opened[0].closed


words = st.lists(st.from_regex(r"[a-z][a-z0-9.]{0,8}", fullmatch=True), max_size=4).map(" ".join)


@given(device=st.integers(1, 99), axis=st.integers(0, 9), msg_id=st.integers(0, 99), w=words)
def test_command_bytes_parse_back_on_the_device(device: int, axis: int, msg_id: int,
                                                w: str) -> None:
    cmd = parse_command(format_command(device, axis, msg_id, w).decode().rstrip("\n"))
    assert (cmd.device, cmd.axis, cmd.id, " ".join(cmd.words), cmd.checksummed) == (
        device, axis, msg_id, w, True)


@given(
    device=st.integers(1, 99), axis=st.integers(0, 9), msg_id=st.none() | st.integers(0, 99),
    ok=st.booleans(), busy=st.booleans(), flag=st.sampled_from(["--", "WR", "FS", "NI"]),
    data=st.from_regex(r"[0-9A-Z]{1,6}( [0-9A-Z]{1,3}){0,3}", fullmatch=True),
    flip=st.integers(0, 60),
)
def test_reply_round_trip_and_corruption(device: int, axis: int, msg_id: int | None, ok: bool,
                                         busy: bool, flag: str, data: str, flip: int) -> None:
    line = format_reply(device, axis, msg_id, ok, busy, flag, data, checksummed=True)
    r = parse_reply(line)
    assert r is not None
    assert (r.device, r.axis, r.id, r.ok, r.busy, r.flag, r.data) == (
        device, axis, msg_id, ok, busy, flag, data)
    body = line.rstrip("\r\n")
    i = 1 + flip % (len(body) - 4)  # a character before the checksum
    changed = body[:i] + chr(ord(body[i]) ^ 0x01) + body[i + 1:]
    assert parse_reply(changed) is None  # one changed byte always changes the LRC


def test_bad_checksum_is_not_a_command() -> None:
    with pytest.raises(BadFrame):
        parse_command("/1 1 00 get pos:2D")
    assert parse_command("/1 1 00 get pos:2c").checksummed  # hex case does not matter


def test_config_from_dict_and_its_errors() -> None:
    cfg = StageConfig.from_dict({"port": "socket://127.0.0.1:9", "max_velocity_m_s": 0.004,
                                 "accel_m_s2": 1}, source="rig.yaml")
    assert cfg.max_velocity_m_s == 0.004 and cfg.accel_m_s2 == 1.0 and cfg.baud == 115200
    cases = [
        ({"port": "x", "speed": 1}, "speed"),
        ({"port": "x", "baud": "fast"}, "baud"),
        ({"port": "x", "max_velocity_m_s": -1}, "max_velocity_m_s"),
        ({"port": "x", "travel_min_m": 0.2}, "travel_max_m"),
        ({"port": "x", "device": 0}, "device"),
        ({"port": "x", "reply_timeout_s": True}, "reply_timeout_s"),
        ({"baud": 9600}, "port"),
    ]
    for data, key in cases:
        with pytest.raises(ConfigError, match=rf"rig\.yaml.*{key}") as e:
            StageConfig.from_dict(data, source="rig.yaml")
        bad = next((v for k, v in data.items() if k == key), None)
        if bad is not None:
            assert repr(bad) in str(e.value)
