# Sourced by the scripts: the repo's .venv on PATH, and a private, local-only ROS graph.
# ROS_DOMAIN_ID is left as it is: unset, every launch script run gets a free private domain
# of its own (launch/common.sh, vib_twin/ros_domain.py); set, it joins that domain's graph.
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export PATH="$ROOT/.venv/bin:$PATH"
export VIRTUAL_ENV="$ROOT/.venv"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
