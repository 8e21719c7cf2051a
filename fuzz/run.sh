#!/bin/sh
# Fuzz the C protocol decoder, the command handler and the firmware application with libFuzzer,
# then report what was reached:
#
#   1. fuzz_decoder   whole byte streams through the decoder and the handler (fuzz_decoder.c)
#   2. fuzz_commands  structure-aware: fuzzed payloads inside valid (and validly signed) frames,
#                     so the command validation and the signature check of protocol.c are
#                     reached (fuzz_commands.c); prints how often each validation outcome was
#                     hit by the final corpus
#   3. fuzz_firmware  fw_app over a fake HAL: ticks (stale/failed IMU and encoders, slow ticks,
#                     missed ticks), signed frames of every host->fw message, raw link bytes and
#                     ring overruns, Roboteq replies, the HC-06 set-up (fuzz_firmware.c)
#   4. coverage       the final corpora replayed once through a clang source-based coverage
#                     build (ASan + UBSan too), llvm-cov per file: protocol.c, proto_frame.c,
#                     fw_app.c, roboteq.c, ringbuf.c, hc06.c
#   5. differential   every input of both protocol corpora decoded by the C decoder (host cffi
#                     build) and the Python one (host/link) and compared (fuzz/differential.py)
#   6. summary        executions, crashes, coverage and the load average: printed and written
#                     to OUT/summary.json (fuzz/summary.py)
#
# Two builds: the fuzzing one is fast (-O2, ASan + UBSan, libFuzzer's edge coverage without
# comparison tracing, and only the fuzz targets - protocol.c, proto_frame.c, siphash.c, fw_app.c
# and the drivers - instrumented for coverage feedback; the estimators and controllers they
# drive are compiled without it); the coverage build only replays the corpora.
#
#   fuzz/run.sh [SECONDS]          SECONDS of fuzzing (default 60, a third per harness), e.g.
#                                  fuzz/run.sh 20 for the CI smoke run
#   fuzz/run.sh --soak [SECONDS]   SECONDS of fuzzing (default 600) with FUZZ_JOBS processes
#                                  per harness (default 2); fails unless protocol.c and
#                                  proto_frame.c reach FUZZ_MIN_BRANCHES % (default 95) of
#                                  their branches
#
# The builds are kept in FUZZ_BUILD (default OUT) with the hash of everything they are made from
# (sources, headers, flags, compiler version, this script): a run whose inputs are unchanged
# reuses them (the tests point FUZZ_BUILD at make fuzz's build/fuzz), under a lock (flock).
#
# Environment: FUZZ_OUT (run directory: corpora, logs, coverage, summary; default build/fuzz),
# FUZZ_BUILD (the builds, default FUZZ_OUT), FUZZ_JOBS, FUZZ_SANITIZE (the
# fuzzing build's sanitizers, default address,undefined), FUZZ_MAX_LEN (longest input, bytes,
# default 1024), FUZZ_MIN_BRANCHES, FUZZ_CC, PY.
# Needs clang with libFuzzer (Debian: apt-get install clang; llvm-profdata and llvm-cov come
# with it). Exit status: 0 no crash and C/Python agree, 1 a crash, sanitizer report, oracle
# failure or C/Python difference (the reproducer is in OUT/NAME-crash-* or diff-*), or (soak)
# coverage below the bound, 2 no clang or a bad argument.
set -eu
START_S=$(date +%s)
LOAD_START=$(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo unknown)
SOAK=0
if [ "${1:-}" = "--soak" ]; then
    SOAK=1
    shift
fi
SECONDS_TO_RUN=${1:-$([ "$SOAK" -eq 1 ] && echo 600 || echo 60)}
case $SECONDS_TO_RUN in
    ''|*[!0-9]*) echo "fuzz/run.sh: SECONDS must be a whole number of seconds, not '$SECONDS_TO_RUN'" >&2
                 exit 2 ;;
esac
JOBS=${FUZZ_JOBS:-$([ "$SOAK" -eq 1 ] && echo 2 || echo 1)}
MIN_BRANCHES=${FUZZ_MIN_BRANCHES:-95}
SANITIZE=${FUZZ_SANITIZE:-address,undefined}
# The longest input: a stream of a few frames (the largest is 262 bytes), a few dozen command
# records, a firmware script of some seconds. Longer inputs make every execution dearer and
# reach nothing new.
MAX_LEN=${FUZZ_MAX_LEN:-1024}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
OUT=${FUZZ_OUT:-$ROOT/build/fuzz}     # FUZZ_OUT: another run directory (the tests use one)
BUILD=${FUZZ_BUILD:-$OUT}
CC=${FUZZ_CC:-clang}
PY=${PY:-$ROOT/.venv/bin/python}
[ -x "$PY" ] || PY=python3
PROFDATA=${LLVM_PROFDATA:-llvm-profdata}
LLVMCOV=${LLVM_COV:-llvm-cov}

if ! command -v "$CC" >/dev/null 2>&1; then
    echo "fuzz/run.sh: $CC not found (apt-get install clang)" >&2
    exit 2
fi
COVERAGE=1
if ! command -v "$PROFDATA" >/dev/null 2>&1 || ! command -v "$LLVMCOV" >/dev/null 2>&1; then
    echo "fuzz/run.sh: $PROFDATA / $LLVMCOV not found: no coverage report" >&2
    COVERAGE=0
fi
mkdir -p "$OUT/corpus" "$OUT/corpus_commands" "$OUT/corpus_firmware" "$OUT/prof" \
    "$BUILD/fwgen" "$BUILD/cov/obj" "$BUILD/fast/obj"
BUILD=$(cd "$BUILD" && pwd)
rm -f "$OUT"/*.profraw "$OUT"/prof/*.profraw "$OUT"/fuzz_*.log "$OUT"/fuzz_*.cpu "$OUT"/summary.json \
    "$OUT"/fuzz_*-crash-* "$OUT"/fuzz_*-leak-* "$OUT"/fuzz_*-timeout-* "$OUT"/fuzz_*-oom-* \
    "$OUT"/fuzz_*-slow-unit-*

# One build at a time in BUILD (a make fuzz-soak beside the tests): locked until it is ready.
if command -v flock >/dev/null 2>&1; then
    exec 9>"$BUILD/.lock"
    flock 9
fi
# The board constants fw_app_default_cfg reads (the firmware build writes the same file), and
# the link signing key the firmware application embeds (the development key unless KEY is set);
# replaced only when they change, so an unchanged build stays valid.
GEN=$(mktemp -d "$OUT/fwgen.XXXXXX")
"$PY" "$ROOT/firmware/board/board_config.py" --config "$ROOT/codegen/robot.toml" \
    --out "$GEN/board_config.h" >/dev/null
"$PY" -m codegen.robotkey --out "$GEN/robot_key.h" ${KEY:+--key-file "$KEY"} 2>/dev/null
for h in board_config.h robot_key.h; do
    cmp -s "$GEN/$h" "$BUILD/fwgen/$h" || mv "$GEN/$h" "$BUILD/fwgen/$h"
done
rm -rf "$GEN"
COMMON="-std=c99 -g -ffp-contract=off -Wall -Wextra -Werror \
 -I$ROOT/firmware/core/include -I$ROOT/firmware/generated -I$ROOT/firmware/app \
 -I$ROOT/firmware/drivers -I$BUILD/fwgen"
# -fno-sanitize-recover: any undefined behaviour aborts the run instead of printing and going on.
COV_CFLAGS="$COMMON -O1 -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all \
 -fprofile-instr-generate -fcoverage-mapping"
FAST_CFLAGS="$COMMON -O2 -fsanitize=$SANITIZE -fno-sanitize-recover=all"
FAST_FEEDBACK="-fsanitize=fuzzer-no-link -fno-sanitize-coverage=trace-cmp"
FW_SRCS="$ROOT/firmware/app/fw_app.c $ROOT/firmware/drivers/roboteq.c \
 $ROOT/firmware/drivers/ringbuf.c $ROOT/firmware/drivers/hc06.c"

# build DIR: the core and the firmware objects, then the three harnesses, into OUT/DIR
build() {
    dir=$BUILD/$1
    core="" fw=""
    for f in "$ROOT"/firmware/core/src/*.c $FW_SRCS; do
        name=$(basename "$f" .c)
        o="$dir/obj/$name.o"
        if [ "$1" = cov ]; then
            flags=$COV_CFLAGS
        else
            case $name in      # the fuzz targets get coverage feedback, the numeric core not
                protocol|proto_frame|siphash|fw_app|roboteq|ringbuf|hc06)
                    flags="$FAST_CFLAGS $FAST_FEEDBACK" ;;
                *)  flags=$FAST_CFLAGS ;;
            esac
        fi
        # shellcheck disable=SC2086
        "$CC" $flags -c "$f" -o "$o"
        case " $FW_SRCS " in
            *" $f "*) fw="$fw $o" ;;
            *) core="$core $o" ;;
        esac
    done
    [ "$1" = cov ] && flags=$COV_CFLAGS || flags="$FAST_CFLAGS $FAST_FEEDBACK"
    for h in fuzz_decoder fuzz_commands; do
        # shellcheck disable=SC2086
        "$CC" $flags -fsanitize=fuzzer "$ROOT/fuzz/$h.c" $core -lm -o "$dir/$h"
    done
    # shellcheck disable=SC2086
    "$CC" $flags -fsanitize=fuzzer "$ROOT/fuzz/fuzz_firmware.c" $core $fw -lm -o "$dir/fuzz_firmware"
}
# What the builds are made from: a changed byte anywhere in it builds both again.
KEY_NOW=$( { "$CC" --version; echo "$COV_CFLAGS|$FAST_CFLAGS|$FAST_FEEDBACK"
             cat "$0" "$ROOT"/firmware/core/src/*.c "$ROOT"/firmware/core/include/*.h \
                 "$ROOT"/firmware/generated/*.h "$ROOT"/firmware/app/*.[ch] \
                 "$ROOT"/firmware/drivers/*.[ch] "$ROOT"/fuzz/*.[ch] "$BUILD"/fwgen/*.h
           } | cksum)
if [ "$(cat "$BUILD/build.key" 2>/dev/null)" = "$KEY_NOW" ] && \
        [ -x "$BUILD/fast/fuzz_firmware" ] && [ -x "$BUILD/cov/fuzz_firmware" ]; then
    echo "fuzz: the fuzzing and coverage builds in $BUILD are up to date"
else
    rm -f "$BUILD/build.key"
    echo "fuzz: building the fuzzing build (-O2, -fsanitize=fuzzer,$SANITIZE) and the coverage build"
    build fast &
    FAST_PID=$!
    build cov
    wait "$FAST_PID" || { echo "fuzz/run.sh: the fuzzing build failed" >&2; exit 1; }
    echo "$KEY_NOW" >"$BUILD/build.key"
fi
exec 9>&-
"$PY" "$ROOT/fuzz/seed_corpus.py" "$OUT/corpus"
"$PY" "$ROOT/fuzz/seed_corpus.py" --commands "$OUT/corpus_commands"
"$PY" "$ROOT/fuzz/seed_corpus.py" --firmware "$OUT/corpus_firmware"

# The fuzzing time per harness: a third of SECONDS (the builds before and the replay after are
# not counted in it; the summary gives both the fuzzing and the wall-clock time).
PER=$(( (SECONDS_TO_RUN + 2) / 3 ))
FAILED=0

run_one() {     # name corpus: JOBS processes fuzz it for PER seconds
    name=$1 corpus=$2
    pids="" i=0
    while [ "$i" -lt "$JOBS" ]; do
        # `times` after it: the CPU time the machine's load left the process (fuzz/summary.py)
        (cd "$OUT" && "$BUILD/fast/$name" -max_total_time="$PER" -max_len="$MAX_LEN" -print_final_stats=1 \
            -artifact_prefix="$OUT/$name-" "$corpus" >"$OUT/$name-$i.log" 2>&1
         st=$?; times >"$OUT/$name-$i.cpu"; exit "$st") &
        pids="$pids $!"
        i=$((i + 1))
    done
    status=0
    for p in $pids; do
        wait "$p" || status=1
    done
    runs=0
    for log in "$OUT/$name"-[0-9]*.log; do
        n=$(sed -n 's/^stat::number_of_executed_units: *\([0-9]*\).*/\1/p' "$log" | tail -n 1)
        runs=$((runs + ${n:-0}))
    done
    if [ "$status" -ne 0 ]; then
        for log in "$OUT/$name"-[0-9]*.log; do tail -n 30 "$log" >&2; done
        echo "fuzz: $name CRASH after $runs executions (see $OUT/$name-*.log and $OUT/$name-crash-*)" >&2
        [ "$SOAK" -eq 1 ] || exit 1
        FAILED=1
        return 0
    fi
    echo "fuzz: $name: $runs executions in $PER s x $JOBS process(es), no crash (corpus: $(ls "$corpus" | wc -l) inputs)"
}

echo "fuzz: running each harness for $PER s ($JOBS process(es) each, inputs up to $MAX_LEN bytes)"
FUZZ_START_S=$(date +%s)
run_one fuzz_decoder "$OUT/corpus"
run_one fuzz_commands "$OUT/corpus_commands"
run_one fuzz_firmware "$OUT/corpus_firmware"
FUZZ_S=$(( $(date +%s) - FUZZ_START_S ))

# The final corpora once through the coverage build (which has ASan and UBSan too).
replay() {     # name corpus
    (cd "$OUT" && LLVM_PROFILE_FILE="$OUT/prof/$1-%p.profraw" FUZZ_OUTCOMES="$OUT/$1.outcomes" \
        "$BUILD/cov/$1" -runs=0 "$2") >"$OUT/$1.replay.log" 2>&1 || {
        tail -n 30 "$OUT/$1.replay.log" >&2
        echo "fuzz: $1: the corpus replay through the coverage build failed (see $OUT/$1.replay.log)" >&2
        exit 1
    }
}
replay fuzz_decoder "$OUT/corpus"
replay fuzz_commands "$OUT/corpus_commands"
replay fuzz_firmware "$OUT/corpus_firmware"
echo "fuzz: command validation outcomes reached by the fuzz_commands corpus:"
sed -n 's/^/  /p' "$OUT/fuzz_commands.outcomes" | grep -v ' ACK ' || true

if [ "$COVERAGE" -eq 1 ]; then
    "$PROFDATA" merge -sparse "$OUT"/prof/*.profraw -o "$OUT/fuzz.profdata"
    COV_FILES="$ROOT/firmware/core/src/protocol.c $ROOT/firmware/core/src/proto_frame.c \
 $ROOT/firmware/app/fw_app.c $ROOT/firmware/drivers/roboteq.c $ROOT/firmware/drivers/ringbuf.c \
 $ROOT/firmware/drivers/hc06.c"
    OBJECTS="$BUILD/cov/fuzz_commands -object $BUILD/cov/fuzz_decoder -object $BUILD/cov/fuzz_firmware"
    # shellcheck disable=SC2086
    "$LLVMCOV" report $OBJECTS -instr-profile="$OUT/fuzz.profdata" $COV_FILES >"$OUT/coverage.txt"
    # shellcheck disable=SC2086
    "$LLVMCOV" export -summary-only $OBJECTS -instr-profile="$OUT/fuzz.profdata" $COV_FILES \
        >"$OUT/coverage.json"
    echo "fuzz: per-line counts: $LLVMCOV show $OBJECTS -instr-profile=$OUT/fuzz.profdata -show-branches=count FILE.c"
fi

# The differential comparison: the wire bytes of every corpus input, C decoder vs Python.
rm -rf "$OUT/wire_commands"
mkdir -p "$OUT/wire_commands"
(cd "$OUT" && FUZZ_WIRE_OUT="$OUT/wire_commands" "$BUILD/fast/fuzz_commands" -runs=0 corpus_commands) \
    >"$OUT/wire.log" 2>&1 || { tail -n 20 "$OUT/wire.log" >&2; exit 1; }
(cd "$ROOT" && "$PY" fuzz/differential.py "$OUT/corpus" "$OUT/wire_commands") || FAILED=1

set -- --seconds "$SECONDS_TO_RUN" --jobs "$JOBS" --wall-s "$(( $(date +%s) - START_S ))" \
    --fuzz-s "$FUZZ_S" --max-len "$MAX_LEN" \
    --load-start "$LOAD_START" --flags "$FAST_CFLAGS $FAST_FEEDBACK"
if [ "$SOAK" -eq 1 ]; then
    set -- "$@" --soak
    [ "$COVERAGE" -eq 1 ] && set -- "$@" --min-branches "$MIN_BRANCHES"
fi
"$PY" "$ROOT/fuzz/summary.py" "$OUT" "$@" || FAILED=1
exit "$FAILED"
