#!/usr/bin/env bash
# Live-view cost benchmark (issue 13): real-time runs of `rotorhild --controller internal:B`
# without a viewer and with `--live` and a viewer subscribed to every channel (the Foxglove
# maintainers' client, daemon/rotorhild/tests/live/client.cjs), interleaved (without, with,
# then the next round), SECONDS each. Prints per run the missed deadlines, the step-compute
# p50/p99/p99.9 and the wake-lateness p99, read from --summary-json, with the 1-minute load
# average before the run, and the viewer's message count.
#
#   tools/bench-live.sh [--seconds 60] [--rounds 3] [-- ROTORHILD-ARGS...]
#
# Environment: ROTORHILD (default: target/debug/rotorhild, honouring CARGO_TARGET_DIR). Needs
# node and `npm ci` in daemon/rotorhild/tests/live. Not run by CI (its numbers need a quiet
# machine); the live view's correctness tests are daemon/rotorhild/tests/live_view.rs.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=60
rounds=3
extra=()
while [ $# -gt 0 ]; do
  case $1 in
    --seconds) seconds=$2; shift 2 ;;
    --rounds) rounds=$2; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
daemon=${ROTORHILD:-${CARGO_TARGET_DIR:-target}/debug/rotorhild}
[ -x "$daemon" ] || { echo "no $daemon: cargo build -p rotorhild first" >&2; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
port=18765
topics=/rotorhil/sensors,/rotorhil/command,/rotorhil/status,/rotorhil/events

report() {
  python3 - "$1" "$2" "$3" "$4" <<'EOF'
import json, sys
summary, label, load, viewer = sys.argv[1:5]
s = json.load(open(summary))
c, w = s["latency"]["step_compute_ns"], s["latency"]["wake_lateness_ns"]
live = s.get("live") or {}
print(f"{label:8} load {load:>5}  steps {s['steps']:>8}  missed {s['missed_deadlines']:>6} "
      f"({100 * s['missed_deadlines'] / max(s['steps'], 1):.2f} %)  compute p50/p99/p99.9 "
      f"{c['p50']}/{c['p99']}/{c['p999']} ns  wake p99 {w['p99']} ns  "
      f"viewer msgs {viewer}  live dropped {live.get('steps_dropped', '-')}")
EOF
}

for r in $(seq 1 "$rounds"); do
  for mode in without with; do
    load=$(cut -d' ' -f1 /proc/loadavg)
    summary=$work/$mode-$r.json
    args=(--mode realtime --controller internal:B --duration "${seconds}s" --quiet
      --control-socket "$work/c.sock" --summary-json "$summary" "${extra[@]}")
    if [ "$mode" = with ]; then
      # The run waits for the viewer (--live-wait-s), so every step is watched.
      "$daemon" "${args[@]}" --live "127.0.0.1:$port" --live-wait-s 20 >/dev/null 2>>"$work/daemon.log" &
      pid=$!
      sleep 0.5
      node daemon/rotorhild/tests/live/client.cjs "ws://127.0.0.1:$port" "$topics" \
        $((seconds + 40)) >"$work/viewer.jsonl" 2>/dev/null || true
      wait "$pid"
      msgs=$(wc -l <"$work/viewer.jsonl")
    else
      "$daemon" "${args[@]}" >/dev/null 2>>"$work/daemon.log"
      msgs=-
    fi
    report "$summary" "$mode" "$load" "$msgs"
  done
done
