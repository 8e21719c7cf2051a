# One entry point. `make` runs the main job, `make test` the tests; both set up .venv first.
# Fragments: firmware/firmware.mk (K64F image, QEMU, bench).

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
CONFIG ?= codegen/robot.toml
GEN    := firmware/generated
GEN_STAMP := $(GEN)/.stamp

HOST_CC     ?= gcc
CORE_WARN   := -Wall -Wextra -Werror -Wdouble-promotion -Wshadow -Wstrict-prototypes -Wmissing-prototypes
# The core's numeric flags, one file for every build of it (K64F, QEMU, host cffi): without
# -ffp-contract=off gcc fuses multiply-adds into the Cortex-M4F's VFMA and host/target differ.
CORE_FP     := $(shell cat firmware/core/core.flags)
CORE_INC    := -Ifirmware/core/include -I$(GEN)
CORE_SRCS   := $(wildcard firmware/core/src/*.c)

.PHONY: all main venv generate core-check core test report fuzz clean help

all: main

# The main job: design + headers, the K64F image, and the closed-loop demo (all scenarios,
# both controllers, every feedback, through the C core) with its report.
main: generate core-check flash-ready report
	@echo "main job done: firmware in build/k64f/, report in build/report/report.md"

# REPORT_SWEEP=full: the report's sweep section on the full grid with 20 seeds (default reduced)
REPORT_SWEEP ?= reduced
report: $(GEN_STAMP)
	$(PY) -m host report --out build/report --sweep $(REPORT_SWEEP)

help:
	@echo "make            main job: codegen, firmware image, closed-loop demo and report"
	@echo "make report     only the closed-loop simulation report (build/report/);"
	@echo "                REPORT_SWEEP=full for the full sweep section (default reduced)"
	@echo "make test       all tests (pytest)"
	@echo "make generate   render firmware/generated/*.h from $(CONFIG)"
	@echo "make core-check compile the portable core with gcc -Wall -Wextra -Werror"
	@echo "make flash-ready / flash / mps2 / qemu-test / bench   firmware targets"
	@echo "make fuzz       fuzz the C protocol decoder for FUZZ_SECONDS (default 60; needs clang)"

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

venv: $(STAMP)

# Regenerate the headers when the config or the generator changed.
$(GEN_STAMP): $(STAMP) $(CONFIG) $(wildcard codegen/*.py) $(wildcard codegen/templates/*.j2)
	$(PY) -m codegen --config $(CONFIG) --out $(GEN)
	touch $@

generate: $(GEN_STAMP)

core-check: $(GEN_STAMP)
	@mkdir -p build/core-check
	@for f in $(CORE_SRCS); do \
	  $(HOST_CC) $(CORE_FP) $(CORE_WARN) $(CORE_INC) -c $$f -o build/core-check/$$(basename $$f .c).o || exit 1; \
	done
	@echo "core-check: $(words $(CORE_SRCS)) files clean with $(HOST_CC) $(CORE_WARN)"

core: $(GEN_STAMP)
	$(PY) -m host.corebuild

# The emulated-target tests (QEMU replay, PIL) run against build/mps2/*.elf: build them first
# whenever the ARM toolchain is there, so a C change never meets a stale image.
HAVE_ARM_GCC := $(shell command -v arm-none-eabi-gcc 2>/dev/null)

test: $(GEN_STAMP) $(if $(HAVE_ARM_GCC),flash-ready mps2)
	$(PY) -m pytest

# libFuzzer + ASan/UBSan on the C protocol decoder and command handler (needs clang).
FUZZ_SECONDS ?= 60
fuzz: $(STAMP)
	PY=$(PY) fuzz/run.sh $(FUZZ_SECONDS)

clean:
	rm -rf build

-include firmware/firmware.mk
