#!/usr/bin/env bash
# launch/isolation_table.sh [SCENARIO] [OUT_BAG_DIR]
# Starts the recorder, the XY-stage trajectory node and the isolation-table twin; ends when
# the move plus the scenario's settling time is done, stops everything and prints the bag
# path (the only line on stdout). Ctrl-C leaves a complete bag and no process behind.
# A free private ROS domain per run unless ROS_DOMAIN_ID is set (common.sh; its number
# is the first line on stderr).
set -uo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/common.sh"
SCENARIO="${1:-lcd_inspection_diagonal}"
OUT="${2:-bags/isolation_table_${SCENARIO}_$(date +%Y%m%d_%H%M%S)}"
PARAMS="${VIB_TWIN_PARAMS:-$HERE/../config/isolation_table.yaml}"
TOPICS=(/table/imu /table/joint_states /xy_stage/joint_states /xy_stage/trajectory /clock
        /vib_twin/config)

trap vt_interrupted INT TERM

vt_exe bag_recorder -o "$OUT" "${TOPICS[@]}" || exit $?
vt_exe stage_trajectory --ros-args --params-file "$PARAMS" -p "scenario:=$SCENARIO" \
  || { vt_stop_all; exit 127; }
vt_exe isolation_table_sim --ros-args --params-file "$PARAMS" -p "scenario:=$SCENARIO" \
  -p wait_for_subscribers:=1 ${VIB_TWIN_SIM_ARGS:-} || { vt_stop_all; exit 127; }
REC=${LAUNCH_PIDS[0]}; STAGE=${LAUNCH_PIDS[1]}; SIM=${LAUNCH_PIDS[2]}
vt_wait_run "$SIM"; STATUS=$?
# the stage node publishes the last setpoints as the last /clock arrives: let it finish
[ -z "$REC_STATUS" ] && sleep 0.3
kill -INT "$STAGE" 2>/dev/null; wait "$STAGE"; STAGE_STATUS=$?
vt_stop_recorder
if [ "$STATUS" -ne 0 ]; then
  echo "launch: isolation_table_sim failed ($(vt_how "$STATUS"))" >&2
elif [ "$STAGE_STATUS" -ne 0 ]; then
  echo "launch: stage_trajectory failed ($(vt_how "$STAGE_STATUS"))" >&2; STATUS=$STAGE_STATUS
fi
if [ "$REC_STATUS" -ne 0 ]; then
  echo "launch: bag_recorder failed ($(vt_how "$REC_STATUS"))" >&2
  [ "$STATUS" -eq 0 ] && STATUS=$REC_STATUS
fi
echo "$OUT"
exit "$STATUS"
