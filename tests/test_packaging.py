"""The installed package works, not only the editable checkout (issue 12 item 1): .ci/wheel-smoke
builds the wheel, installs it into a fresh venv and runs `simulate` (C core, built on first use
into a per-user cache, and the reference engine), `replay` and `codegen --json` from a folder
outside the tree, through `python -m` and the `nwmr` console script. Skipped only when the
dependencies cannot be installed at all (no package index: exit status 75).
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / ".ci" / "wheel-smoke"


@pytest.mark.slow
def test_installed_wheel_simulates_replays_and_designs():
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # --quick: the report without its sweep section (.ci/run runs the whole command)
    r = subprocess.run(["bash", str(SCRIPT), "--quick", sys.executable], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=1800)
    out = r.stdout + r.stderr
    if r.returncode == 75:
        pytest.skip("offline: the wheel's dependencies cannot be installed (no package index)")
    assert r.returncode == 0, out[-4000:]
    assert "wheel-smoke: ok:" in out
    # issue 23: the working-folder sequence ran, the installed files were left alone, and the
    # robot in a box ran from the install (the wheel carries its image) wherever it can be built
    assert "in a working folder: init, codegen, simulate, report --sweep none," in out, out[-2000:]
    assert "site-packages unchanged" in out
    import shutil
    if shutil.which("arm-none-eabi-gcc") and shutil.which("qemu-system-arm"):
        assert "SKIPPED" not in out.split("wheel-smoke: ok:")[-1]
