# The real rig. Replace every value marked REPLACE with the lab's own before a run;
# `rig validate` (and every run) checks this file before any instrument is contacted.
rig: lab-1

generator:                      # Keysight/Agilent 33522B, raw SCPI socket
  resource: TCPIP::192.168.1.20::5025::SOCKET   # REPLACE: the generator's LAN address
  frequency: 400.0              # Hz, square wave
  antiphase: phase              # channel 2 at 180 degrees (or: polarity)
  output_load: .inf             # the piezo amplifier input is high impedance
  voltage_limit_low: -5.0       # V: the generator refuses anything outside these,
  voltage_limit_high: 5.0       # V  so no command can over-drive the piezos
  max_drive_vpp: 10.0           # V peak-to-peak at 100 % vibration

stage:                          # Zaber stage on its serial line
  port: /dev/ttyUSB0            # REPLACE: or socket://<host>:55551 through a Zaber LAN box
  microstep_m: 0.047625e-6      # REPLACE: lead / (200 x 64) of the stage model in use
  travel_min_m: 0.0
  travel_max_m: 0.05            # REPLACE: the free travel once the cell is mounted
  max_velocity_m_s: 5.0e-3

daq:                            # NI cDAQ, local NI-DAQmx driver (grpc_address null)
  buffer_s: 120                 # each task buffers 2 min of samples: long blocks in slow pulls
  grpc_address: null
  force:                        # load cell under M2, NI 9237 full bridge
    physical_channel: cDAQ1Mod1/ai0
    rate_hz: 1000.0
    mode: bridge
    electrical_mv_per_v: [0.0, 2.0]   # REPLACE: the load cell's calibration certificate
    newtons: [0.0, 10.0]
    excitation_v: 2.5
    bridge_resistance_ohm: 350.0
    range_n: 10.0
  lid:                          # eddy-current lid sensor, NI 9215; not linear:
    physical_channel: cDAQ1Mod2/ai0
    rate_hz: 100.0
    volts: [0.5, 1.2, 2.1, 3.2, 4.5]          # REPLACE: measured with gauge blocks
    metres: [0.002, 0.004, 0.006, 0.008, 0.010]
  accel:                        # IEPE accelerometer buried in the packing, NI 9234
    physical_channel: cDAQ1Mod3/ai0
    rate_hz: 25600.0
    sensitivity_mv_per_g: 100.0       # REPLACE: from the sensor's certificate
    iepe_current_a: 0.002

cell:
  wire_surface: 6e-5 m**2
  wire_depth: 13 mm
  grain_diameter: 1.2 mm
  grain_density: 2600 kg/m**3
  mass_light: 0.2 kg            # REPLACE: M1 and M2 as hung on the wire
  mass_heavy: 0.5 kg
  probe_stiffness: 1e5 N/m
  cell_length: 190 mm
  cell_width: 23 mm
  grain_mass: 0.5 kg            # REPLACE: the beads weighed into the cell (gives phi from the lid)
  lid_offset: 0 mm              # REPLACE: lid reading minus the bed height (lid thickness)
