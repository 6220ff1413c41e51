#!/usr/bin/env bash
# The README's "From the ROS 2 CLI" session, run for real: rhex_sim and flip_controller in lockstep as two
# `ros2 run`s, then ros2 node/param/topic/action commands; what each printed goes to $OUT/session.txt.
# Needs the ros2 CLI (ros2cli), which the suite itself never uses: ROS2=<path of ros2>, default `ros2`.
set -u
cd "$(dirname "$0")/.."
source scripts/env.sh
ROS2=${ROS2:-ros2}
OUT=${OUT:-cli_session}
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-42} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
CFG=$(python -c "from rhex_flip.model.params import config_dir; print(config_dir())")
LOCK=(-p use_sim_time:=true -p sensor_qos:=reliable -p input_sync_timeout:=1.0)
FILES=(--params-file "$CFG/robot.yaml" --params-file "$CFG/surfaces/linoleum.yaml")
rm -rf "$OUT" && mkdir -p "$OUT"
run() { echo "\$ $*" >> "$OUT/session.txt"; "$@" >> "$OUT/session.txt" 2>&1; echo "[exit $?]" >> "$OUT/session.txt"; }

$ROS2 run rhex_flip rhex_sim --ros-args "${FILES[@]}" "${LOCK[@]}" > "$OUT/rhex_sim.log" 2>&1 &
SIM=$!
$ROS2 run rhex_flip flip_controller --ros-args "${FILES[@]}" "${LOCK[@]}" > "$OUT/flip_controller.log" 2>&1 &
CTL=$!
for _ in $(seq 60); do   # the graph is up once the optimizer's action server is
    $ROS2 action list 2>/dev/null | grep -q self_right && break; sleep 1
done
run $ROS2 node list --no-daemon
run $ROS2 param get --no-daemon --timeout 10 /thrust_optimizer max_thrusts
run $ROS2 param set --no-daemon --timeout 10 /thrust_optimizer max_thrusts 3
run $ROS2 param set --no-daemon --timeout 10 /thrust_optimizer controller bogus
run $ROS2 param set --no-daemon --timeout 10 /thrust_optimizer robot.m 9.0
run $ROS2 param describe --no-daemon --timeout 10 /thrust_optimizer max_thrusts
run timeout -s INT 6 $ROS2 topic hz /rhex/hip_torque
run $ROS2 action send_goal --feedback /self_right rhex_flip_msgs/action/SelfRight "{controller: model_based}"
# a background `ros2 run` of a script ignores SIGINT: signal the node processes themselves
echo "\$ SIGINT to the node processes" >> "$OUT/session.txt"
pkill -INT -f "lib/rhex_flip/flip_controller"; pkill -INT -f "lib/rhex_flip/rhex_sim"
wait $CTL; echo "flip_controller exit $?" >> "$OUT/session.txt"
wait $SIM; echo "rhex_sim exit $?" >> "$OUT/session.txt"
cat "$OUT/session.txt"
