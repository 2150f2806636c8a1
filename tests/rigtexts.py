"""A minimal rig config and the endpoints it takes its addresses from, for the tests of
rig configs (shared, so that a change to the config format is made once)."""

from __future__ import annotations

MINIMAL_RIG = """\
rig: bench-test
endpoints: ports.json
generator:
  resource: ${fgen}
stage:
  port: ${stage}
daq:
  grpc_address: ${daq}
  force: {physical_channel: "${daq_channels.force}", rate_hz: 1000.0, mode: bridge,
          electrical_mv_per_v: [0.0, 2.0], newtons: [0.0, 10.0], range_n: 10.0}
cell:
  mass_light: 200 g
  mass_heavy: 0.5 kg
"""

PORTS = {"fgen": "TCPIP::127.0.0.1::5025::SOCKET", "stage": "socket://127.0.0.1:4001",
         "stage_pty": "/dev/pts/9", "daq": "127.0.0.1:31763",
         "daq_channels": {"force": "cDAQ1Mod1/ai0", "lid": "cDAQ1Mod2/ai0",
                          "accelerometer": "cDAQ1Mod3/ai0"}}
