#!/usr/bin/env bash
# Set up .venv if needed (Python packages only; nothing outside the repo), then the main job:
# every twin runs its paper scenario live on ROS 2, records a bag under bags/, and a short
# analysis of each bag is printed.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
STAMP="$(date +%Y%m%d_%H%M%S)"
echo "== vib-twin modes cab_seat"
vib-twin modes cab_seat
echo "== live run: launch/cab_seat.sh bumps_both_sides_4p4kmh"
BAG="$(bash launch/cab_seat.sh bumps_both_sides_4p4kmh "bags/cab_seat_bumps_both_sides_4p4kmh_$STAMP")"
echo "== vib-twin analyze $BAG"
vib-twin analyze "$BAG"
echo "== vib-twin modes isolation_table"
vib-twin modes isolation_table
echo "== live run: launch/isolation_table.sh lcd_inspection_diagonal"
BAG="$(bash launch/isolation_table.sh lcd_inspection_diagonal "bags/isolation_table_lcd_inspection_diagonal_$STAMP")"
echo "== vib-twin analyze $BAG"
vib-twin analyze "$BAG"
echo "== vib-twin modes reflexion_joint"
vib-twin modes reflexion_joint
echo "== live run: launch/yaw_test.sh (rig + PD controller in lockstep over DDS)"
BAG="$(bash launch/yaw_test.sh "bags/reflexion_joint_yaw_test_$STAMP")"
echo "== vib-twin analyze $BAG"
vib-twin analyze "$BAG"
echo "== vib-twin report (every run of this demo)"
vib-twin report bags/*_"$STAMP" --out bags/report
