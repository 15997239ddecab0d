#!/usr/bin/env bash
# launch/cab_seat.sh [SCENARIO] [OUT_BAG_DIR]
# Starts the recorder and the cab-seat twin, waits for the scenario to end, stops
# everything and prints the bag path (the only line on stdout). Ctrl-C stops the run
# early and still leaves a complete bag and no process behind.
# A free private ROS domain per run unless ROS_DOMAIN_ID is set (common.sh; its number
# is the first line on stderr).
set -uo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/common.sh"
SCENARIO="${1:-bumps_both_sides_4p4kmh}"
OUT="${2:-bags/cab_seat_${SCENARIO}_$(date +%Y%m%d_%H%M%S)}"
PARAMS="${VIB_TWIN_PARAMS:-$HERE/../config/cab_seat.yaml}"
TOPICS=(/seat/imu /cab/imu /cab/joint_states /cab/mounts /clock /vib_twin/config)

trap vt_interrupted INT TERM

vt_exe bag_recorder -o "$OUT" "${TOPICS[@]}" || exit $?
REC=${LAUNCH_PIDS[0]}
vt_exe cab_seat_sim --ros-args --params-file "$PARAMS" -p "scenario:=$SCENARIO" \
  -p wait_for_subscribers:=1 ${VIB_TWIN_SIM_ARGS:-} || { vt_stop_all; exit 127; }
SIM=${LAUNCH_PIDS[1]}
vt_wait_run "$SIM"; STATUS=$?
vt_stop_recorder
if [ "$STATUS" -ne 0 ]; then
  echo "launch: cab_seat_sim failed ($(vt_how "$STATUS"))" >&2
fi
if [ "$REC_STATUS" -ne 0 ]; then
  echo "launch: bag_recorder failed ($(vt_how "$REC_STATUS"))" >&2
  [ "$STATUS" -eq 0 ] && STATUS=$REC_STATUS
fi
echo "$OUT"
exit "$STATUS"
