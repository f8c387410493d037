#!/usr/bin/env bash
# Set and verify the FTDI latency timer of a USB-serial port (default /dev/u2d2 or /dev/ttyUSB0).
#   scripts/set_latency_timer.sh [PORT] [MS]      (needs root to write sysfs)
# Exit status: 0 set and verified, 1 could not set, 2 not an FTDI port.
set -euo pipefail
PORT="${1:-}"
MS="${2:-1}"
if [ -z "$PORT" ]; then
    if [ -e /dev/u2d2 ]; then PORT=/dev/u2d2; else PORT=/dev/ttyUSB0; fi
fi
DEV="$(basename "$(readlink -f "$PORT")")"
SYSFS="/sys/bus/usb-serial/devices/$DEV/latency_timer"
if [ ! -e "$SYSFS" ]; then
    echo "$PORT ($DEV): no $SYSFS - not an FTDI USB-serial port" >&2
    exit 2
fi
BEFORE="$(cat "$SYSFS")"
echo "$MS" > "$SYSFS" 2>/dev/null || { echo "$PORT: cannot write $SYSFS (run as root?); it reads $BEFORE ms" >&2; exit 1; }
AFTER="$(cat "$SYSFS")"
if [ "$AFTER" != "$MS" ]; then
    echo "$PORT: wrote $MS but latency_timer reads $AFTER ms" >&2
    exit 1
fi
echo "$PORT: latency_timer $BEFORE ms -> $AFTER ms"
