"""`make` on a machine without the ARM toolchain (issue #14): the firmware targets stop before
compiling with the one-line install command; the main job and `make test` build everything
else and say what they skipped. Simulated with an ARM_PREFIX whose gcc does not exist.

Every make here runs with `-W SOURCE` ("what if SOURCE had just changed"): the ARM objects and
images are stale whatever build/ holds, so a target that reached the compiler before the check
fails here even on a machine whose images are fresh (before the fix, the test passed exactly
there and failed only in a fresh clone). -W only pretends: no file is touched."""
import shutil
import subprocess

import pytest

from sim_helpers import ROOT

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
MISSING = "ARM_PREFIX=nwmr-no-such-toolchain-"
# a core source (in every image) and a board-layer source (K64F and the PIL/sim images)
STALE = ["-W", "firmware/core/src/app.c", "-W", "firmware/app/fw_app.c"]


def make(*args):
    return subprocess.run(["make", "-s", MISSING, *STALE, *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_the_stale_sources_exist():
    # -W on a file that does not exist would make nothing stale and the tests below vacuous
    for f in STALE[1::2]:
        assert (ROOT / f).is_file(), f


@pytest.mark.parametrize("jobs", [[], ["-j2"]], ids=["serial", "j2"])
@pytest.mark.parametrize("target", ["flash-ready", "flash", "mps2", "bench", "qemu-test",
                                    "build/mps2/firmware-replay.elf", "build/k64f/firmware.elf"])
def test_firmware_targets_stop_with_the_install_command(target, jobs):
    r = make(*jobs, target)
    assert r.returncode == 2, r.stdout + r.stderr
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "nwmr-no-such-toolchain-gcc not found" in err[0], r.stderr
    assert "apt-get install gcc-arm-none-eabi" in err[0]
    assert "No such file" not in r.stderr and "CC [" not in r.stdout, r.stdout + r.stderr


@pytest.mark.parametrize("target", ["main", "test"])
def test_main_job_and_tests_skip_the_firmware_and_say_so(target):
    r = make("-n", target)                      # the plan only: nothing is run
    assert r.returncode == 0, r.stderr
    assert "skipping the K64F image" in r.stdout
    assert "apt-get install gcc-arm-none-eabi" in r.stdout
    assert "-mcpu=cortex-m4" not in r.stdout    # no ARM compile planned
