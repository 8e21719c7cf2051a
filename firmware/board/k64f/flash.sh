#!/bin/sh
# flash.sh - program the FRDM-K64F over its OpenSDA/CMSIS-DAP probe with pyocd.
# Usage: sh firmware/board/k64f/flash.sh build/k64f/firmware.hex
HEX="${1:-build/k64f/firmware.hex}"
if [ ! -f "$HEX" ]; then
    echo "flash: $HEX not found: run 'make flash-ready' first" >&2
    exit 2
fi
if [ -x .venv/bin/pyocd ]; then
    PYOCD=.venv/bin/pyocd
elif command -v pyocd >/dev/null 2>&1; then
    PYOCD=pyocd
else
    echo "flash: pyocd is not installed. Install it with '.venv/bin/pip install pyocd' (or 'pip install pyocd'), then run 'make flash' again." >&2
    exit 2
fi
OUT=$("$PYOCD" list --probes 2>&1)
if ! echo "$OUT" | grep -q -i -E "^ *[0-9]+ "; then
    echo "flash: no debug probe found. Connect the FRDM-K64F's OpenSDA USB port (J26, marked SDA) and check that its firmware is CMSIS-DAP/DAPLink." >&2
    exit 2
fi
exec "$PYOCD" flash -t k64f "$HEX"
