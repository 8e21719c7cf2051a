"""`make` on a machine without the ARM toolchain (issue #14): the firmware targets stop before
compiling with the one-line install command; the main job and `make test` build everything
else and say what they skipped. Simulated with an ARM_PREFIX whose gcc does not exist."""
import shutil
import subprocess

import pytest

from sim_helpers import ROOT

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
MISSING = "ARM_PREFIX=nwmr-no-such-toolchain-"


def make(*args):
    return subprocess.run(["make", "-s", MISSING, *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("target", ["flash-ready", "mps2", "bench", "qemu-test"])
def test_firmware_targets_stop_with_the_install_command(target):
    r = make(target)
    assert r.returncode == 2
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "nwmr-no-such-toolchain-gcc not found" in err[0]
    assert "apt-get install gcc-arm-none-eabi" in err[0]
    assert "No such file" not in r.stderr and "CC [" not in r.stdout


@pytest.mark.parametrize("target", ["main", "test"])
def test_main_job_and_tests_skip_the_firmware_and_say_so(target):
    r = make("-n", target)                      # the plan only: nothing is run
    assert r.returncode == 0, r.stderr
    assert "skipping the K64F image" in r.stdout
    assert "apt-get install gcc-arm-none-eabi" in r.stdout
    assert "-mcpu=cortex-m4" not in r.stdout    # no ARM compile planned
