"""Samples per second the simulated DAQ delivers through the real `nidaqmx` client.

``python -m simulators.bench daq [--out FILE.json] [--blocks 10000,100000,1000000]
[--seconds S] [--server process|thread]``

Workload: one continuous task of three voltage channels (cDAQ1Mod2/ai0:2, NI 9215 at
its 100 kS/s maximum) read with `AnalogMultiChannelReader.read_many_sample` into a
preallocated array, in virtual time (the DAQ paces; nothing waits on the wall clock).
Goal: >= 10 M samples/s (all channels together). The device server runs in a child
process by default, as the real one would; `--server thread` shares this process and
its GIL. Where the time goes is measured apart for one block: the sample source, the
server's reply encoding, the client's protobuf decode and numpy copy; the rest is gRPC
transport and the client's per-call overhead.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import platform
import time
from typing import Any

import grpc
import nidaqmx
import numpy as np
from nidaqmx._stubs import nidaqmx_pb2 as pb
from nidaqmx.constants import AcquisitionType
from nidaqmx.grpc_session_options import GrpcSessionOptions
from nidaqmx.stream_readers import AnalogMultiChannelReader

from simulators.clock import VirtualClock
from simulators.daq import DaqGrpcServer, DefaultSource
from simulators.daq.wire import ReadReply

GOAL = 10e6  # samples/s, all channels together
CHANNELS = "cDAQ1Mod2/ai0:2"
N_CHANNELS = 3
RATE = 100_000.0  # S/s per channel
OPTIONS = [("grpc.max_receive_message_length", -1), ("grpc.max_send_message_length", -1)]


def _serve(conn: Any) -> None:
    """Child process: run a server, send its address, stop when the parent says so."""
    with DaqGrpcServer(VirtualClock()) as srv:
        conn.send(srv.address)
        conn.recv()


class _Server:
    def __init__(self, mode: str) -> None:
        self.mode = mode
        if mode == "thread":
            self._srv = DaqGrpcServer(VirtualClock()).start()
            self.address = self._srv.address
        else:
            ctx = multiprocessing.get_context("spawn")
            self._conn, child = ctx.Pipe()
            self._proc = ctx.Process(target=_serve, args=(child,), daemon=True)
            self._proc.start()
            self.address = self._conn.recv()

    def close(self) -> None:
        if self.mode == "thread":
            self._srv.stop()
        else:
            self._conn.send("stop")
            self._proc.join(10)


def _measure(address: str, block: int, seconds: float) -> dict[str, float]:
    channel = grpc.insecure_channel(address, options=OPTIONS)
    name = f"bench{block}"
    with nidaqmx.Task(name, grpc_options=GrpcSessionOptions(channel, name)) as task:
        task.ai_channels.add_ai_voltage_chan(CHANNELS, min_val=-10.0, max_val=10.0)
        task.timing.cfg_samp_clk_timing(RATE, sample_mode=AcquisitionType.CONTINUOUS)
        task.start()
        reader = AnalogMultiChannelReader(task.in_stream)
        reader.verify_array_shape = False
        data = np.empty((N_CHANNELS, block))
        reader.read_many_sample(data, block)  # warm-up: connections, first allocation
        reads, t0 = 0, time.perf_counter()
        while reads < 3 or time.perf_counter() - t0 < seconds:
            reader.read_many_sample(data, block)
            reads += 1
        wall = time.perf_counter() - t0
    channel.close()
    samples = reads * block * N_CHANNELS
    return {"block": block, "reads": reads, "wall_s": wall, "samples_per_s": samples / wall,
            "mb_per_s": samples * 8 / wall / 1e6, "us_per_read": wall / reads * 1e6,
            "virtual_s_per_wall_s": reads * block / RATE / wall}


def _breakdown(block: int, repeats: int = 3) -> dict[str, float]:
    """Seconds per block of each stage, measured without gRPC."""
    source = DefaultSource()
    chans = [f"cDAQ1Mod2/ai{i}" for i in range(N_CHANNELS)]

    def best(fn: Any) -> float:
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return min(times)

    src = best(lambda: [source.samples(c, "voltage", 0, block, RATE) for c in chans])
    def encode() -> Any:  # a fresh reply each time, as the server makes one per read
        reply = ReadReply(block * N_CHANNELS, block)
        reply.values[:] = 1.0
        return reply.encode()

    enc = best(encode)
    wire = encode()
    dec = best(lambda: pb.ReadAnalogF64Response.FromString(wire))
    msg = pb.ReadAnalogF64Response.FromString(wire)
    out = np.empty((N_CHANNELS, block))

    def assign() -> None:  # what nidaqmx's _assign_numpy_array does with the reply
        out.flat[:len(msg.read_array)] = msg.read_array

    copy = best(assign)
    return {"source_s": src, "encode_s": enc, "decode_s": dec, "client_copy_s": copy}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m simulators.bench daq",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="write the figures as JSON to this file")
    parser.add_argument("--blocks", default="10000,100000,1000000",
                        help="samples per channel per read, comma separated")
    parser.add_argument("--seconds", type=float, default=2.0, help="wall time per block size")
    parser.add_argument("--server", choices=("process", "thread"), default="process")
    args = parser.parse_args(argv)
    try:
        blocks = [int(b) for b in args.blocks.split(",")]
    except ValueError:
        parser.error(f"--blocks must be integers, got {args.blocks!r}")
    server = _Server(args.server)
    rows = []
    try:
        for block in blocks:
            row = _measure(server.address, block, args.seconds)
            row.update(_breakdown(block))
            per_read = row["wall_s"] / row["reads"]
            row["grpc_and_client_s"] = per_read - row["source_s"] - row["encode_s"] \
                - row["decode_s"] - row["client_copy_s"]
            rows.append(row)
    finally:
        server.close()
    print(f"DAQ through nidaqmx: {N_CHANNELS} channels at {RATE:g} S/s, server in a "
          f"{args.server}; goal {GOAL / 1e6:g} M samples/s")
    print(f"{'block':>9} {'reads':>6} {'MS/s':>7} {'MB/s':>7} {'ms/read':>8} "
          f"{'virt s/s':>9} | per read, ms: {'source':>7} {'encode':>7} {'decode':>7} "
          f"{'copy':>7} {'rest':>7}")
    for r in rows:
        ms = {k: r[k] * 1e3 for k in ("source_s", "encode_s", "decode_s", "client_copy_s",
                                      "grpc_and_client_s")}
        print(f"{r['block']:>9} {r['reads']:>6} {r['samples_per_s'] / 1e6:>7.2f} "
              f"{r['mb_per_s']:>7.0f} {r['us_per_read'] / 1e3:>8.2f} "
              f"{r['virtual_s_per_wall_s']:>9.0f} |               {ms['source_s']:>7.2f} "
              f"{ms['encode_s']:>7.2f} {ms['decode_s']:>7.2f} {ms['client_copy_s']:>7.2f} "
              f"{ms['grpc_and_client_s']:>7.2f}")
    best = max(r["samples_per_s"] for r in rows)
    print(f"best {best / 1e6:.2f} M samples/s: goal {'met' if best >= GOAL else 'NOT met'}")
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump({"benchmark": "daq", "goal_samples_per_s": GOAL, "server": args.server,
                       "channels": N_CHANNELS, "rate_hz": RATE, "python": platform.python_version(),
                       "machine": platform.machine(), "rows": rows}, fh, indent=2)
    return 0
