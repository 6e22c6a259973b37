#!/usr/bin/env bash
# Esc against a running F12 render in Blender 3.4 with a window (Xvfb, xdotool): prints how long
# Blender took from the key press to the render's cancel handler. Needs xvfb and xdotool.
#     tools/esc_cancel_check.sh [RSM|CYCLES]
set -euo pipefail
cd "$(dirname "$0")/.."
log=$(mktemp)
display=:$((90 + RANDOM % 9))
Xvfb "$display" -screen 0 1280x800x24 -nolisten tcp >/dev/null 2>&1 &
xvfb=$!
trap 'kill $xvfb 2>/dev/null || true; rm -f "$log"' EXIT
export DISPLAY=$display
sleep 1
blender --factory-startup --python tools/esc_cancel_check.py -- "$log" "${1:-RSM}" >/dev/null 2>&1 &
pid=$!
for _ in $(seq 150); do grep -q start "$log" 2>/dev/null && break; sleep 0.2; done
sleep 4  # the render is well under way (it would take minutes)
xdotool mousemove 640 400
pressed=$(date +%s.%N)
xdotool key Escape
for _ in $(seq 200); do grep -qE "cancel|complete" "$log" && break; sleep 0.05; done
cat "$log"
awk -v p="$pressed" '/test_break|returned|cancel|complete/ {printf "%s %.2f s after Esc\n", $1, $2 - p}' "$log"
kill "$pid" 2>/dev/null || true
