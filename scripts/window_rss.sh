#!/usr/bin/env bash
# The trainer window's memory over time: runs the real window (`clem sim`) on a virtual X
# screen (Xvfb) for MINUTES, samples its resident set size (VmRSS in /proc/PID/status) every
# INTERVAL_S seconds from the moment the scene is ready, and prints
#
#   t_s,rss_mb,frames          one row per sample (frames: drawn so far, from the trainer's
#                              status line, CLEM_TRAINER_STATUS_EVERY_S)
#   growth after warm-up ...   the least-squares slope of RSS over the samples after
#                              WARMUP_S, in MB per hour and MB per frame drawn
#
# While it runs the mouse hovers over the view and presses the needle into the skin and
# withdraws it (W) every sample, so that the per-frame paths (picking, deforming, uploading,
# the force plot) all run. Extra arguments go to `clem sim` (e.g. --device udp:127.0.0.1:47000).
#
# Needs: apt-get install -y xvfb xdotool. Without a GPU Mesa draws on the CPU: llvmpipe over
#        GL with the base image, lavapipe over Vulkan with mesa-vulkan-drivers libvulkan1 (the
#        "scene ready" line names the adapter and backend). NODEVICE_SELECT=1 (set here)
#        silences Mesa's device-select warning.
# Usage: scripts/window_rss.sh MINUTES [clem sim args]
#   BIN=target/debug/clem   the binary (cargo build -p clem; BIN=target/release/clem for
#                           the release profile)
#   SIZE=1280x720           the window's size (at least 640x400); smaller draws faster on
#                           llvmpipe
#   INTERVAL_S=10 WARMUP_S=60
#   MAX_MB_PER_H=           when set, exit 1 if the growth after warm-up is above it
set -euo pipefail

cd "$(dirname "$0")/.."
BIN=${BIN:-target/debug/clem}
SIZE=${SIZE:-1280x720}
INTERVAL_S=${INTERVAL_S:-10}
WARMUP_S=${WARMUP_S:-60}
W=${SIZE%x*}
H=${SIZE#*x}

if [[ "${1:-}" == "--inside" ]]; then
    # On the X server xvfb-run started: --inside MINUTES [clem sim args].
    minutes=$2
    shift 2
    log=$(mktemp)
    NODEVICE_SELECT=1 CLEM_TRAINER_STATUS_EVERY_S=$INTERVAL_S "$BIN" sim "$@" 2>"$log" &
    pid=$!
    trap 'kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -f "$log"' EXIT
    win=$(xdotool search --sync --name "subclavian puncture trainer" | head -n 1)
    xdotool windowmove "$win" 0 0 windowsize "$win" "$W" "$H" || true
    xdotool windowfocus --sync "$win" 2>/dev/null || true
    for _ in $(seq 1 1200); do
        grep -q "scene ready" "$log" && break
        kill -0 "$pid" 2>/dev/null || { cat "$log" >&2; exit 1; }
        sleep 0.5
    done
    grep "scene ready" "$log" >&2 || { echo "the scene did not get ready" >&2; exit 1; }
    # The 3D view is the window minus the 360-point side panel: aim at its middle.
    cx=$(((W - 360) / 2))
    cy=$((H / 2))
    t0=$(date +%s.%N)
    end=$(echo "$t0 + 60 * $minutes" | bc)
    echo "t_s,rss_mb,frames"
    k=0
    while :; do
        kill -0 "$pid" 2>/dev/null || { echo "the trainer stopped:" >&2; cat "$log" >&2; exit 1; }
        now=$(date +%s.%N)
        rss_kb=$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status")
        frames=$(grep -o 'status: [0-9]* s, [0-9]* frames' "$log" | tail -n 1 | awk '{print $4}' || true)
        printf '%.0f,%.1f,%s\n' "$(echo "$now - $t0" | bc)" "$(echo "$rss_kb / 1024" | bc -l)" \
            "${frames:-0}"
        [[ $(echo "$now >= $end" | bc) == 1 ]] && break
        # Hover a little off the middle, press 6 mm in, let go, withdraw.
        xdotool mousemove $((cx + (k % 5) * 8 - 16)) $((cy + (k % 3) * 8 - 8)) || true
        xdotool mousedown 1 mousemove_relative 0 30 || true
        sleep 1
        xdotool mouseup 1 || true
        sleep 1
        xdotool key w || true
        k=$((k + 1))
        next=$(echo "$t0 + $INTERVAL_S * ($k)" | bc)
        wait_s=$(echo "$next - $(date +%s.%N)" | bc)
        [[ $(echo "$wait_s > 0" | bc) == 1 ]] && sleep "$wait_s"
    done
    grep "clem trainer: device" "$log" >&2 || true
    exit 0
fi

minutes=${1:?usage: scripts/window_rss.sh MINUTES [clem sim args]}
shift
[[ -x "$BIN" ]] || { echo "$BIN not found: cargo build -p clem (or set BIN)" >&2; exit 1; }
table=$(mktemp)
trap 'rm -f "$table"' EXIT
xvfb-run -a -s "-screen 0 ${W}x${H}x24" "$0" --inside "$minutes" "$@" | tee "$table"
awk -F, -v warm="$WARMUP_S" -v max="${MAX_MB_PER_H:-}" -v size="$SIZE" '
    NR > 1 && $1 >= warm { n++; sx += $1; sy += $2; sxx += $1 * $1; sxy += $1 * $2
        if (n == 1) { f0 = $3; r0 = $2; t0 = $1 } f1 = $3; r1 = $2; t1 = $1 }
    END {
        if (n < 2) { print "too few samples after the warm-up of " warm " s" > "/dev/stderr"; exit 1 }
        slope = (n * sxy - sx * sy) / (n * sxx - sx * sx)
        frames = f1 - f0
        printf "growth after warm-up (t >= %d s, %d samples, %s): %.1f MB/h (%.1f MB from %.1f to %.1f MB over %d s)", \
            warm, n, size, slope * 3600, r1 - r0, r0, r1, t1 - t0
        if (frames > 0) printf "; %d frames, %.2f fps, %.4f MB/frame", frames, frames / (t1 - t0), (slope * (t1 - t0)) / frames
        printf "\n"
        if (max != "" && slope * 3600 > max) exit 1
    }' "$table"
