#!/usr/bin/env bash
# One-off: takes docs/img/live-view.png from a real session (not run by CI; see
# docs/live-view.md, "The shipped layout"). A real-time run of the built-in rig at 2100 rpm
# serves the live view; once the rotor has settled, headless Chromium opens Foxglove Studio
# 1.48's core with config/foxglove-layout.json (shoot.cjs); two control requests during the
# shot give the Events panel something to show.
#
#   tools/live-screenshot/session.sh [BIN_DIR] [OUT.png]
#
# BIN_DIR holds rotorhild and rotorhil (default target/debug). Needs node, `npm ci` here, and
# chromium. Environment: LIVE_PORT (8765), LIVE_RATE_HZ (1000), SPEED_RPM (2100), SETTLE_S (10),
# SHOT_S (40: how long the page runs before the screenshot).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bin="$(cd "${1:-$here/../../target/debug}" && pwd)"
out="$(realpath -m "${2:-$here/../../docs/img/live-view.png}")"
work="$(mktemp -d)"
sock="$work/control.sock"
port="${LIVE_PORT:-8765}"
shot_s="${SHOT_S:-40}"

"$bin/rotorhild" --mode realtime --controller internal:B --speed-rpm "${SPEED_RPM:-2100}" \
  --duration 900s --live "127.0.0.1:$port" --live-rate-hz "${LIVE_RATE_HZ:-1000}" \
  --control-socket "$sock" --quiet --summary-json "$work/summary.json" 2>"$work/rotorhild.err" &
daemon=$!
trap 'kill "$daemon" 2>/dev/null || true; wait "$daemon" 2>/dev/null || true' EXIT
sleep "${SETTLE_S:-10}"

ctl="$bin/rotorhil ctl --socket $sock"
node "$here/shoot.cjs" --live "ws://127.0.0.1:$port" --wait-s "$shot_s" --out "$out" \
  --at "$((shot_s / 4)):$ctl set-unbalance 2.3e-5 --phase-deg 90" \
  --at "$((shot_s / 2)):$ctl set-unbalance 2.3e-5 --phase-deg 0"
# The docs keep the image under 300 KB: 256 colours (pngquant, Debian's package) if it is there.
if command -v pngquant >/dev/null; then
  pngquant --force --skip-if-larger --quality 70-95 --output "$out" -- "$out" || true
fi
ls -l "$out" >&2
kill -TERM "$daemon"
wait "$daemon" || true
trap - EXIT
grep "live view\|missed" "$work/rotorhild.err" | tail -n 3 >&2 || true
echo "summary: $work/summary.json" >&2
