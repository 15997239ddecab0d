#!/usr/bin/env bash
# launch/yaw_test.sh [OUT_BAG_DIR]
# The durability rig's yaw test (seed 002 §5) in lockstep: the recorder, the yaw-test
# controller and the rig twin; ends when the test is done, stops everything and prints the
# bag path (the only line on stdout). Exit status: non-zero if any process failed; stderr
# names which (a dead controller: the rig stops after command_timeout with a complete bag).
# Extra parameters: VIB_TWIN_RIG_ARGS / VIB_TWIN_CONTROLLER_ARGS (e.g. "-p duration:=2.5").
set -uo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/common.sh"
OUT="${1:-bags/reflexion_joint_yaw_test_$(date +%Y%m%d_%H%M%S)}"
PARAMS="${VIB_TWIN_PARAMS:-$HERE/../config/reflexion_joint.yaml}"
TOPICS=(/rig/actuator_state /rig/actuator_wrench /rig/joint_states /rig/constraint_efforts
        /yaw_test/reference /vib_twin/config)

trap vt_interrupted INT TERM

vt_exe bag_recorder -o "$OUT" "${TOPICS[@]}" || exit $?
# shellcheck disable=SC2086
vt_exe yaw_controller --ros-args --params-file "$PARAMS" ${VIB_TWIN_CONTROLLER_ARGS:-} \
  || { vt_stop_all; exit 127; }
# shellcheck disable=SC2086
vt_exe joint_rig_sim --ros-args --params-file "$PARAMS" -p wait_for_subscribers:=1 \
  ${VIB_TWIN_RIG_ARGS:-} || { vt_stop_all; exit 127; }
REC=${LAUNCH_PIDS[0]}; CTRL=${LAUNCH_PIDS[1]}; RIG=${LAUNCH_PIDS[2]}
vt_wait_run "$RIG"; STATUS=$?
# Did the controller end before the rig? (then it is why the rig stopped)
CTRL_GONE=0; kill -0 "$CTRL" 2>/dev/null || CTRL_GONE=1
kill -INT "$CTRL" 2>/dev/null; wait "$CTRL"; CTRL_STATUS=$?
vt_stop_recorder
if [ "$CTRL_GONE" -eq 1 ] && [ "$CTRL_STATUS" -ne 0 ] && [ "$CTRL_STATUS" -ne 130 ]; then
  echo "launch: yaw_controller failed ($(vt_how "$CTRL_STATUS")) during the test;" \
    "joint_rig_sim stopped with $(vt_how "$STATUS")" >&2
  [ "$STATUS" -eq 0 ] && STATUS=$CTRL_STATUS
elif [ "$STATUS" -ne 0 ]; then
  echo "launch: joint_rig_sim failed ($(vt_how "$STATUS"))" >&2
elif [ "$CTRL_STATUS" -ne 0 ]; then
  echo "launch: yaw_controller failed ($(vt_how "$CTRL_STATUS"))" >&2; STATUS=$CTRL_STATUS
fi
if [ "$REC_STATUS" -ne 0 ]; then
  echo "launch: bag_recorder failed ($(vt_how "$REC_STATUS"))" >&2
  [ "$STATUS" -eq 0 ] && STATUS=$REC_STATUS
fi
echo "$OUT"
exit "$STATUS"
