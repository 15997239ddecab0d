# Seed 000 Table 2: the cab and seat modes measured by impact test (Hz). No sigma is stated:
# vib-twin calibrate takes 1 % of each frequency.
modes:
  - {frequency_hz: 2.18, dominant: seat_z}
  - {frequency_hz: 16.12, dominant: cab_roll}
  - {frequency_hz: 22.87, dominant: cab_pitch}
  - {frequency_hz: 34.87, dominant: cab_z}
