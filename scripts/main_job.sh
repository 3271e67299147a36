#!/usr/bin/env bash
# The main job: the randvib node on the built-in truss, a real service call and a sweep
# through ROS 2 (loopback only), the sweep plot and the node's MCAP log written under
# output/run-<time>/, the node stopped, the log summarised and verified against the code.
# Run through `make run`, which sets up .venv.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=.venv/bin
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
out="output/run-$(date +%Y%m%d-%H%M%S)"
mkdir -p "$out"

"$bin/randvib_node" --ros-args -p log_path:="$out/randvib.mcap" > "$out/node.log" 2>&1 &
node_pid=$!
stop_node() {
    if kill -0 "$node_pid" 2>/dev/null; then
        kill -INT "$node_pid"
        wait "$node_pid" || true
    fi
}
trap stop_node EXIT

echo "== service call: component at node 8, x, f_c = 144.4 Hz, mu = 0.001 (paper case A)"
"$bin/randvib" ros call --node 8 --direction x --fc 144.4 --mu 0.001 --no-arrays --timeout 60
echo "== sweep action: 120 f_c x 3 mu, case A"
"$bin/randvib" ros sweep --node 8 --direction x --fc 20:500:120 --mu 0.001,0.01,0.1 \
    --plot "$out/sweep.png" --json > "$out/sweep.json"
"$bin/python" - "$out/sweep.json" <<'PY'
import json, sys
result = json.load(open(sys.argv[1]))
for mu, env, fc in zip(result['mu'], result['envelope_sigma_g'], result['envelope_fc_hz']):
    print(f'mu = {mu:<6g} envelope {env:7.2f} g at f_c = {fc:7.2f} Hz')
PY
stop_node
trap - EXIT
echo "== wrote:"
ls -l "$out"
echo "== the MCAP log: $out/randvib.mcap"
"$bin/randvib" bag info "$out/randvib.mcap"
echo "== the log recomputed with today's code"
"$bin/randvib" bag verify "$out/randvib.mcap"
