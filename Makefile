# One entry point. `make` runs the main job, `make test` the tests; both set up .venv first.
# Fragments: firmware/firmware.mk (K64F image, QEMU, bench).

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
CONFIG ?= codegen/robot.toml
GEN    := firmware/generated
GEN_STAMP := $(GEN)/.stamp

# Every matrix the tools and tests handle is tiny: OpenBLAS's worker threads only cost CPU time
# (the report took 23 s of CPU with them, 13 s without, on a busy 2-core machine).
export OPENBLAS_NUM_THREADS ?= 1

HOST_CC     ?= gcc
CORE_WARN   := -Wall -Wextra -Werror -Wdouble-promotion -Wshadow -Wstrict-prototypes -Wmissing-prototypes
# The core's numeric flags, one file for every build of it (K64F, QEMU, host cffi): without
# -ffp-contract=off gcc fuses multiply-adds into the Cortex-M4F's VFMA and host/target differ.
CORE_FP     := $(shell cat firmware/core/core.flags)
CORE_INC    := -Ifirmware/core/include -I$(GEN)
CORE_SRCS   := $(wildcard firmware/core/src/*.c)

.PHONY: all main venv generate check-generated core-check core test test-fast test-profile twin-test sim-robot report evaluate fuzz fuzz-soak clean help firmware-skipped arm-toolchain

all: main

# The ARM toolchain is checked before anything uses it: without it `make` builds everything
# else and says what it skipped; the firmware targets stop with the install command.
ARM_PREFIX   ?= arm-none-eabi-
ARM_INSTALL  := sudo apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm
HAVE_ARM_GCC := $(shell command -v $(ARM_PREFIX)gcc 2>/dev/null)

# The main job: design + headers, the K64F image, and the closed-loop demo (all scenarios,
# both controllers, every feedback, through the C core) with its report.
main: generate core-check $(if $(HAVE_ARM_GCC),flash-ready,firmware-skipped) report
	@echo "main job done: $(if $(HAVE_ARM_GCC),firmware in build/k64f/,firmware SKIPPED (no $(ARM_PREFIX)gcc)), report in build/report/report.md"

firmware-skipped:
	@echo "make: $(ARM_PREFIX)gcc not found: skipping the K64F image (build/k64f/); install the ARM toolchain with: $(ARM_INSTALL)"

arm-toolchain:
ifeq ($(HAVE_ARM_GCC),)
	@echo "error: $(ARM_PREFIX)gcc not found (the firmware targets need it); install the ARM toolchain with: $(ARM_INSTALL)" >&2; exit 2
endif

# firmware.mk also lists it first in these goals' own rules and as an order-only prerequisite of
# every ARM compile and link (a prerequisite named only here is worked through after those).
flash-ready flash mps2 qemu-test bench: arm-toolchain

# The report is a file with real prerequisites: `make` reruns the ~27 s simulation only when the
# headers, the config, the C core or the host code changed.
REPORT     := build/report/report.md
REPORT_IN  := $(GEN_STAMP) $(CONFIG) $(CORE_SRCS) $(wildcard firmware/core/include/*.h) \
              $(wildcard $(GEN)/*.h) firmware/core/core.flags $(wildcard host/core/cdef/*.h) \
              $(shell find host codegen -name '*.py' -not -path '*/__pycache__/*' 2>/dev/null) \
              $(wildcard host/simc/*) $(wildcard build/evaluate/evaluate.json)

# REPORT_SWEEP=full: the report's sweep section on the full grid: 20 seeds for Fig. 4, 100 for the scheduling comparison (default reduced: 2 and 8)
REPORT_SWEEP ?= reduced
# ... and publishes it as docs/results.md (committed: the figures a reader of the repository sees,
# with the machine and the date they were measured on; tests/test_readme_claims.py fails when the
# committed copy's cited numbers are not what the code prints now)
RESULTS_DOC := docs/results.md
$(REPORT): $(REPORT_IN)
	NWMR_EVAL_DATA=$(EVAL_DATA) $(PY) -m host report --out build/report --sweep $(REPORT_SWEEP) \
	  --results $(RESULTS_DOC)

# Every estimator and baseline on the recordings with truth (a few minutes; not part of `make`):
# writes build/evaluate/evaluate.json, which the next `make report` shows as a table.
EVAL_DATA ?= ../shared/data/broad-dev
evaluate: $(GEN_STAMP)
	$(PY) -m host evaluate $(EVAL_DATA) --out build/evaluate/evaluate.json

report: $(REPORT)

help:
	@echo "make            main job: codegen, firmware image, closed-loop demo and report"
	@echo "make report     only the closed-loop simulation report (build/report/), published as"
	@echo "                docs/results.md;"
	@echo "                REPORT_SWEEP=full for the full sweep section (default reduced)"
	@echo "make evaluate   score every estimator and baseline on EVAL_DATA (default ../shared/data/broad-dev)"
	@echo "make test       all tests (pytest; first checks firmware/generated/ is what the config renders);"
	@echo "                on every core (TEST_JOBS: cores + 1 workers; 0: one process, N: N, auto: one per core)"
	@echo "make test-fast  the quick subset: no slow, QEMU or socket tests (FAST_JOBS: one worker per core)"
	@echo "make test-profile  CPU seconds per test, subprocesses included: the most expensive"
	@echo "                tests and files (PROFILE_ARGS=pytest arguments; default the quick subset)"
	@echo "make twin-test  the K64F image on the board twin (python -m host twin)"
	@echo "make sim-robot  the robot in a box: QEMU runs the firmware over a simulated robot at"
	@echo "                socket://127.0.0.1:\$$SIM_PORT (default 5555) until Ctrl-C (SIM_ARGS=--fast ...)"
	@echo "make generate   render firmware/generated/*.h from $(CONFIG), and docs/config.md"
	@echo "make check-generated  fail when firmware/generated/ is not what $(CONFIG) renders"
	@echo "                (overwrites nothing; make test and CI run it first)"
	@echo "make core-check compile the portable core with gcc -Wall -Wextra -Werror"
	@echo "make flash-ready / flash / mps2 / qemu-test / bench   firmware targets (bench: instruction"
	@echo "                counts, flash/RAM, stack -> build/bench.json and docs/performance.md)"
	@echo "make fuzz       fuzz the protocol decoder, the command handler and the firmware app (fake"
	@echo "                HAL, Roboteq parser, ring buffers, HC-06) for FUZZ_SECONDS in all (default"
	@echo "                60; needs clang): branch coverage per file, C/Python differential"
	@echo "make fuzz-soak  the same as a long run: FUZZ_SOAK_SECONDS of fuzzing (default 600),"
	@echo "                2 processes per harness; executions, crashes, coverage -> build/fuzz/summary.json"
	@echo "make clean      remove build/ (images, reports, the checkout's C core build)"
	@echo "make venv       create .venv with the package and its dev extras"

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

venv: $(STAMP)

# Regenerate the headers when the config or the generator changed.
$(GEN_STAMP): $(STAMP) $(CONFIG) $(wildcard codegen/*.py) $(wildcard codegen/templates/*.j2) $(wildcard $(GEN)/*.h)
	$(PY) -m codegen --config $(CONFIG) --out $(GEN)
	touch $@

generate: $(GEN_STAMP) docs/config.md

# The config reference (docs/config.md, a generated file): every key of the config with unit,
# range, default and meaning, from codegen/config.py KEY_DOCS and the packaged config.
docs/config.md: $(STAMP) codegen/config.py codegen/robot.toml
	@mkdir -p docs
	$(PY) -m codegen --config-reference > $@.tmp && mv $@.tmp $@

# Fails when firmware/generated/ is not byte for byte what the config renders (a hand edit, or a
# config change without `make generate`), and overwrites nothing: `make test` and CI run it
# before anything could regenerate (when it passes, a later regeneration rewrites no file).
check-generated: $(STAMP)
	@$(PY) -m codegen --config $(CONFIG) --out $(GEN) --check || { \
	  echo "make: $(GEN)/ is not what $(CONFIG) renders (hand-edited or stale headers; nothing was overwritten): run 'make generate' (python -m codegen) to regenerate them, then commit" >&2; exit 1; }

core-check: $(GEN_STAMP)
	@mkdir -p build/core-check
	@for f in $(CORE_SRCS); do \
	  $(HOST_CC) $(CORE_FP) $(CORE_WARN) $(CORE_INC) -c $$f -o build/core-check/$$(basename $$f .c).o || exit 1; \
	done
	@echo "core-check: $(words $(CORE_SRCS)) files clean with $(HOST_CC) $(CORE_WARN)"

core: $(GEN_STAMP)
	$(PY) -m host.core.build

# The suite runs in TEST_JOBS parallel processes (pytest-xdist; TEST_JOBS=0: in this process, as
# plain pytest; auto: one per core). The default is one more than the cores: some tests wait in
# real time on an emulated robot or a link time-out, and the extra worker computes meanwhile.
# Set-up the tests share is made once per run under a file lock (tests/conftest.py
# once_per_run, the C core's and the images' builds).
CORES := $(shell getconf _NPROCESSORS_ONLN 2>/dev/null || echo 1)
TEST_JOBS ?= $(shell echo $$(( $(CORES) + 1 )))
# make test-fast: one worker per core (FAST_JOBS; the quick subset has no real-time waits)
FAST_JOBS ?= $(CORES)
PYTEST_JOBS := -n $(TEST_JOBS)
# The suite starts several hundred Python processes (every CLI test, every xdist worker). With
# PYTHONDONTWRITEBYTECODE set (some shells and containers set it), none of them may write the
# bytecode cache: each compiles the project's modules from source again and each worker
# rewrites every test module's asserts again. The caches go to __pycache__/ (git-ignored), as
# without the variable.
PYTEST := env -u PYTHONDONTWRITEBYTECODE $(PY) -m pytest

# The emulated-target tests (QEMU replay, PIL) run against build/mps2/*.elf: build them first
# whenever the ARM toolchain is there, so a C change never meets a stale image.
test: check-generated $(if $(HAVE_ARM_GCC),flash-ready mps2,firmware-skipped)
	$(PYTEST) $(PYTEST_JOBS)

# The board twin: build/k64f/firmware.elf run unchanged on the emulated FRDM-K64F (host/twin;
# needs unicorn, in the dev extras). `make test` runs the same tests (they skip without unicorn).
twin-test: $(GEN_STAMP) flash-ready
	$(PY) -m pytest tests/test_twin.py

# The robot in a box (python -m host sim-robot): builds build/mps2/firmware-sim.elf when needed,
# runs it in QEMU and prints the socket:// URL for monitor / calibrate; Ctrl-C stops it.
SIM_PORT ?= 5555
SIM_ARGS ?=
sim-robot: $(STAMP) build/mps2/firmware-sim.elf
	$(PY) -m host sim-robot --port $(SIM_PORT) $(SIM_ARGS)

# The quick subset (pytest markers in tests/conftest.py): no slow, QEMU or socket tests, and
# --quick: property tests with a fifth of their examples (make test runs everything in full).
# --dist loadfile: each test module runs in one worker, so a module's fixtures (designs, booted
# boards) are made once, not once per worker: the quick subset is mostly such short tests.
test-fast: check-generated
	$(PYTEST) -n $(FAST_JOBS) --dist loadfile -m "not slow and not qemu and not socket" --quick

# CPU seconds per test, its subprocesses included (wall-clock --durations rank tests by how busy
# a shared machine was): the most expensive tests and files of PROFILE_ARGS (default the quick
# subset; PROFILE_ARGS= for every test), from build/test-profile/ (tests/profile_helpers.py).
PROFILE_ARGS ?= -m "not slow and not qemu and not socket" --quick
test-profile: check-generated $(if $(HAVE_ARM_GCC),flash-ready mps2,firmware-skipped)
	@rm -f build/test-profile/cpu-*.jsonl
	$(PYTEST) $(PYTEST_JOBS) $(PROFILE_ARGS) --cpu-times build/test-profile/cpu; \
	  status=$$?; $(PY) tests/profile_helpers.py build/test-profile/cpu 30; exit $$status

# libFuzzer + ASan/UBSan (needs clang): three harnesses (whole streams; fuzzed payloads in valid
# frames; fw_app over a fake HAL with the drivers), branch coverage per file, then the protocol
# corpora decoded by C and Python and compared (fuzz/run.sh).
FUZZ_SECONDS ?= 60
fuzz: $(STAMP)
	PY=$(PY) fuzz/run.sh $(FUZZ_SECONDS)

# The long run outside CI: FUZZ_SOAK_SECONDS (default 600) of fuzzing, FUZZ_JOBS (default 2)
# processes per harness, then the corpus replay; prints the executions, crashes and branch
# coverage per file, writes build/fuzz/summary.json, and fails on a crash or when protocol.c
# or proto_frame.c cover fewer than FUZZ_MIN_BRANCHES % (default 95).
FUZZ_SOAK_SECONDS ?= 600
fuzz-soak: $(STAMP)
	PY=$(PY) fuzz/run.sh --soak $(FUZZ_SOAK_SECONDS)

clean:
	rm -rf build

-include firmware/firmware.mk
