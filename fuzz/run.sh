#!/bin/sh
# Fuzz the C protocol decoder and command handler with libFuzzer (clang -fsanitize=fuzzer,
# address,undefined) for SECONDS (default 60) and print the crash-free execution count.
#
#   fuzz/run.sh [SECONDS]        e.g. fuzz/run.sh 10 for a CI smoke run
#
# Needs clang with libFuzzer (Debian: apt-get install clang). Exit status: 0 no crash,
# 1 a crash or sanitizer report (the reproducer is in build/fuzz/crash-*), 2 no clang.
set -eu
SECONDS_TO_RUN=${1:-60}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
OUT="$ROOT/build/fuzz"
CC=${FUZZ_CC:-clang}
PY=${PY:-$ROOT/.venv/bin/python}
[ -x "$PY" ] || PY=python3

if ! command -v "$CC" >/dev/null 2>&1; then
    echo "fuzz/run.sh: $CC not found (apt-get install clang)" >&2
    exit 2
fi
mkdir -p "$OUT/corpus"
echo "fuzz: building fuzz_decoder with $CC -fsanitize=fuzzer,address,undefined"
# -fno-sanitize-recover: any undefined behaviour aborts the run instead of printing and going on.
"$CC" -std=c99 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
    -ffp-contract=off -Wall -Wextra -Werror \
    -I"$ROOT/firmware/core/include" -I"$ROOT/firmware/generated" \
    "$ROOT/fuzz/fuzz_decoder.c" "$ROOT"/firmware/core/src/*.c -lm -o "$OUT/fuzz_decoder"
"$PY" "$ROOT/fuzz/seed_corpus.py" "$OUT/corpus"
echo "fuzz: running for ${SECONDS_TO_RUN} s"
LOG="$OUT/fuzz.log"
set +e
(cd "$OUT" && ./fuzz_decoder -max_total_time="$SECONDS_TO_RUN" -max_len=4096 -print_final_stats=1 \
    -artifact_prefix="$OUT/" corpus) >"$LOG" 2>&1
STATUS=$?
set -e
RUNS=$(sed -n 's/^stat::number_of_executed_units: *\([0-9]*\).*/\1/p' "$LOG" | tail -n 1)
if [ "$STATUS" -ne 0 ]; then
    tail -n 40 "$LOG" >&2
    echo "fuzz: CRASH after ${RUNS:-?} executions (see $LOG and $OUT/crash-*)" >&2
    exit 1
fi
echo "fuzz: ${RUNS:-?} executions in ${SECONDS_TO_RUN} s, no crash (corpus: $(ls "$OUT/corpus" | wc -l) inputs)"
