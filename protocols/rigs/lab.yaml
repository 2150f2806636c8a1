# The real rig: a template. Copy it and replace every "REPLACE: ..." value with the lab's
# own; until then loading it fails, naming each one (`file:line key: not filled in`).
# `rig validate` (and every run) checks this file before any instrument is contacted.
rig: lab-1

generator:                      # Keysight/Agilent 33522B, raw SCPI socket
  model: keysight-33500b        # or siglent-sdg (its keys: README, "Instruments")
  resource: "REPLACE: the generator's LAN address, e.g. TCPIP::192.168.1.20::5025::SOCKET"
  frequency: 400 Hz             # square wave
  antiphase: phase              # channel 2 at 180 degrees (or: polarity)
  output_load: .inf             # the piezo amplifier input is high impedance
  voltage_limit_low: -5 V       # the generator refuses anything outside these,
  voltage_limit_high: 5 V       # so no command can over-drive the piezos
  max_drive_vpp: 10.0           # V peak-to-peak at 100 % vibration (the key names its unit)

stage:                          # Zaber stage on its serial line
  model: zaber-ascii
  port: "REPLACE: the stage's serial device (or socket://<host>:55551 through a Zaber LAN box), e.g. /dev/ttyUSB0"
  microstep_m: "REPLACE: lead / (200 x 64) of the stage model in use, in m, e.g. 0.047625e-6"
  travel_min_m: 0.0
  travel_max_m: "REPLACE: the free travel once the cell is mounted, in m, e.g. 0.05"
  max_velocity_m_s: 5.0e-3

daq:                            # NI cDAQ, local NI-DAQmx driver (grpc_address null)
  model: ni-daqmx
  buffer_s: 120                 # each task buffers 2 min of samples: long blocks in slow pulls
  grpc_address: null
  force:                        # load cell under M2, NI 9237 full bridge
    physical_channel: cDAQ1Mod1/ai0
    rate_hz: 1000.0
    mode: bridge
    electrical_mv_per_v: "REPLACE: the load cell's calibration certificate: mV/V at 0 N and at the newtons' second point, e.g. [0.0, 2.0]"
    newtons: [0.0, 10.0]
    excitation_v: 2.5
    bridge_resistance_ohm: 350.0
    range_n: 10.0
  lid:                          # eddy-current lid sensor, NI 9215; not linear:
    physical_channel: cDAQ1Mod2/ai0
    rate_hz: 100.0
    volts: "REPLACE: the sensor's volts at each of the heights in metres, measured with gauge blocks, e.g. [0.5, 1.2, 2.1, 3.2, 4.5]"
    metres: [0.002, 0.004, 0.006, 0.008, 0.010]
  accel:                        # IEPE accelerometer buried in the packing, NI 9234
    physical_channel: cDAQ1Mod3/ai0
    rate_hz: 25600.0
    sensitivity_mv_per_g: "REPLACE: from the sensor's certificate, in mV/g, e.g. 100.0"
    iepe_current_a: 0.002

cell:
  wire_surface: 6e-5 m**2
  wire_depth: 13 mm
  grain_diameter: 1.2 mm
  grain_density: 2600 kg/m**3
  mass_light: "REPLACE: M1 as hung on the wire, e.g. 0.2 kg"
  mass_heavy: "REPLACE: M2 as hung on the wire, resting on the force probe, e.g. 0.5 kg"
  probe_stiffness: 1e5 N/m
  cell_length: 190 mm
  cell_width: 23 mm
  grain_mass: "REPLACE: the beads weighed into the cell (gives phi from the lid), e.g. 0.5 kg"
  lid_offset: "REPLACE: lid reading minus the bed height (lid thickness), e.g. 0 mm"
