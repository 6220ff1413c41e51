#!/usr/bin/env bash
# The whole test suite on a loaded machine: `flip_sweep --jobs 2` trials (ROS domains 1-101, apart from the
# tests' 110-229) and two CPU hogs run beside it until it ends. Prints pytest's summary; exit code: pytest's.
# For a check by hand, never in .ci/run (CI stays unloaded). Run `make setup` first.
set -u
cd "$(dirname "$0")/.."
source scripts/env.sh
out=$(mktemp -d /tmp/rhex_loaded.XXXXXX)
done_flag=$out/done
# The sweeps in a session of their own: the end stops their whole process group (sweep, workers, trials and
# nodes) with SIGTERM, a stop as Ctrl-C's (a background job of a script ignores SIGINT).
setsid bash -c 'while [ ! -f "$1" ]; do
    scripts/ros2run rhex_flip flip_sweep --jobs 2 --seeds 20 --scenarios linoleum,carpet --out "$2/sweep_$RANDOM" \
      > /dev/null 2>&1
  done' sweeps "$done_flag" "$out" &
sweeps=$!
hogs=()
for _ in 1 2; do python -c "while True: pass" & hogs+=($!); done
python -m pytest test -q -p no:cacheprovider "$@"
rc=$?
touch "$done_flag"
kill "${hogs[@]}" 2>/dev/null
kill -TERM -- "-$sweeps" 2>/dev/null
for _ in $(seq 30); do kill -0 -- "-$sweeps" 2>/dev/null || break; sleep 1; done
kill -KILL -- "-$sweeps" 2>/dev/null
wait "$sweeps" 2>/dev/null
echo "loaded_test: pytest exit $rc (sweep output in $out)"
exit $rc
