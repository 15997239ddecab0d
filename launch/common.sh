# Shared by the launch scripts: find executables, start/stop processes, clean Ctrl-C.
# Executables: the console scripts on PATH (repo .venv, pip install) or `ros2 run vib_twin`
# after a colcon build on a ROS 2 machine.
# Isolation: localhost-only discovery and, unless ROS_DOMAIN_ID is set, a private ROS domain
# per run (vt_ros_domain below), so two experiments, or a test and a robot, never cross-talk.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
LAUNCH_PIDS=()
LAUNCH_NAMES=()

vt_exe() {  # vt_exe NAME ARGS... -> runs in background, records its pid
  local name="$1"; shift
  if command -v "$name" >/dev/null 2>&1; then
    "$name" "$@" &
  elif command -v ros2 >/dev/null 2>&1; then
    ros2 run vib_twin "$name" "$@" &
  else
    echo "launch: cannot find executable '$name' (activate the .venv or source install/setup.bash)" >&2
    return 127
  fi
  LAUNCH_PIDS+=("$!")
  LAUNCH_NAMES+=("$name")
}

vt_interrupted() {  # trap handler: stop everything, still print the bag path ($OUT)
  echo "launch: interrupted, stopping" >&2
  vt_stop_all
  echo "$OUT"
  exit 130
}

vt_stop_all() {  # SIGINT every child still running, wait up to 5 s, then SIGKILL
  local pid
  for pid in "${LAUNCH_PIDS[@]}"; do kill -INT "$pid" 2>/dev/null || true; done
  local deadline=$((SECONDS + 5))
  for pid in "${LAUNCH_PIDS[@]}"; do
    while kill -0 "$pid" 2>/dev/null && [ $SECONDS -lt $deadline ]; do sleep 0.05; done
    kill -0 "$pid" 2>/dev/null && kill -KILL "$pid" 2>/dev/null
    wait "$pid" 2>/dev/null || true
  done
}

vt_how() {  # vt_how STATUS -> "status 2" or "killed by signal 9 (KILL)"
  if [ "$1" -gt 128 ]; then echo "killed by signal $(($1 - 128)) ($(kill -l "$(($1 - 128))"))"
  else echo "status $1"; fi
}

vt_wait_run() {  # vt_wait_run PID: wait for the run's main process; if the recorder (started
  # first, LAUNCH_PIDS[0]) ends before it (a full disk, a crash), stop the run: an experiment
  # nobody records is lost time. Returns PID's status; REC_STATUS is then set.
  local pid="$1" rec="${LAUNCH_PIDS[0]}" other
  REC_STATUS=""
  while kill -0 "$pid" 2>/dev/null; do
    if ! kill -0 "$rec" 2>/dev/null; then
      wait "$rec"; REC_STATUS=$?
      echo "launch: bag_recorder stopped during the run ($(vt_how "$REC_STATUS")); stopping" \
        "the run" >&2
      [ "$REC_STATUS" -eq 0 ] && REC_STATUS=1  # it must not end before the run
      for other in "${LAUNCH_PIDS[@]:1}"; do kill -INT "$other" 2>/dev/null || true; done
      break
    fi
    sleep 0.1
  done
  wait "$pid"
}

vt_stop_recorder() {  # SIGINT the recorder (unless it ended already) and set REC_STATUS
  if [ -z "${REC_STATUS:-}" ]; then
    kill -INT "${LAUNCH_PIDS[0]}" 2>/dev/null; wait "${LAUNCH_PIDS[0]}"; REC_STATUS=$?
  fi
}

vt_python() {  # the Python of the installed executables: the one beside them (a venv), else
  local dir  # python3 on PATH (a colcon install: setup.bash puts vib_twin on PYTHONPATH)
  dir="$(dirname "$(command -v bag_recorder 2>/dev/null || echo ./none)")"
  if [ -x "$dir/python3" ]; then echo "$dir/python3"; else echo python3; fi
}

vt_ros_domain() {  # exports ROS_DOMAIN_ID: as given, else a free domain reserved for this run
  local given="${ROS_DOMAIN_ID:-}" domain status python
  python="$(vt_python)"
  # the reservation lasts while this script ($$) lives; vib_twin/ros_domain.py says how
  domain="$(ROS_DOMAIN_ID="$given" "$python" -m vib_twin.ros_domain --owner $$)"; status=$?
  if [ "$status" -ne 0 ]; then  # 2: it said why in one line
    [ "$status" -eq 2 ] || echo "launch: '$python -m vib_twin.ros_domain' failed with" \
      "status $status; set ROS_DOMAIN_ID to choose a ROS domain" >&2
    exit 2
  fi
  export ROS_DOMAIN_ID="$domain"
  if [ -n "${given// /}" ]; then
    echo "launch: ROS domain $domain (from ROS_DOMAIN_ID)" >&2
  else
    echo "launch: ROS domain $domain (private; set ROS_DOMAIN_ID to join another graph)" >&2
  fi
}

vt_ros_domain
