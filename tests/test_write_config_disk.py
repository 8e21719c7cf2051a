"""--write-config on a full disk and odd targets (issue #13 item 8), for both
`python -m codegen calibrate-gyro FILE --write-config TARGET` and
`python -m host calibrate gyro --csv FILE --write-config --config TARGET`:

* a full file system (ENOSPC), a read-only one (EROFS) and no permission (EACCES): one line on
  stderr, exit 2, the config byte for byte unchanged, no temporary file left behind;
* a config that is itself a mount point (a bind-mounted file: rename over it fails with EBUSY)
  and a symlink into another file system: the write succeeds, into the real file.

The real file-system cases run in a private user + mount namespace (`unshare -rm`, the mounts
vanish with it) on small tmpfs mounts; they are skipped where unshare or tmpfs is unavailable.
"""
from __future__ import annotations

import errno
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
from codegen.tomlcompat import tomllib
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "codegen" / "robot.toml"


def still_csv(path: Path) -> np.ndarray:
    rng = np.random.default_rng(3)
    g = rng.normal([0.01, -0.02, 0.005], 0.002, size=(50, 3))
    path.write_text("gx,gy,gz\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in g) + "\n")
    return g


def commands(csv: Path, target: Path) -> dict[str, list[str]]:
    return {
        "codegen": [sys.executable, "-m", "codegen", "calibrate-gyro", str(csv),
                    "--write-config", str(target)],
        "host": [sys.executable, "-m", "host", "calibrate", "gyro", "--csv", str(csv),
                 "--write-config", "--config", str(target)],
    }


def _sh(*argv: str) -> None:
    subprocess.run(argv, check=True, capture_output=True)


def _run(argv) -> dict:
    r = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT)
    return {"rc": r.returncode, "stdout": r.stdout, "stderr": r.stderr}


def scenario(kind: str, work: Path) -> dict:
    """Runs inside the namespace: set up the mounts of ``kind``, run both CLIs, report."""
    csv = work / "still.csv"
    still_csv(csv)
    out: dict = {}
    for tool in ("codegen", "host"):
        d = work / f"{kind}-{tool}"
        d.mkdir()
        _sh("mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(d))
        target = d / "robot.toml"
        shutil.copy(CONFIG, target)
        real = target
        if kind == "enospc":
            with open(d / "fill", "wb", buffering=0) as fh:   # fill it to the last block
                try:
                    while True:
                        fh.write(b"\0" * 1024)
                except OSError:
                    pass
                for n in (256, 16, 1):              # and the last few bytes
                    try:
                        while True:
                            fh.write(b"\0" * n)
                    except OSError:
                        pass
        elif kind == "readonly":
            _sh("mount", "-o", "remount,ro", str(d))
        elif kind == "bind":                         # the config file is itself a mount point
            src = work / f"src-{tool}"
            src.mkdir()
            _sh("mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(src))
            shutil.copy(CONFIG, src / "robot.toml")
            _sh("mount", "--bind", str(src / "robot.toml"), str(target))
        elif kind == "symlink":                      # a link from the work dir into the tmpfs
            target = work / f"link-{tool}.toml"
            target.symlink_to(real)
        before = real.read_bytes()
        res = _run(commands(csv, target)[tool])
        res["unchanged"] = real.read_bytes() == before
        res["is_symlink"] = target.is_symlink()
        res["files"] = sorted(p.name for p in d.iterdir())
        try:
            res["gyro_offset"] = tomllib.loads(real.read_text())["calibration"]["gyro_offset_rad_s"]
        except Exception as exc:                     # a truncated config
            res["gyro_offset"] = repr(exc)
        res["comments_kept"] = real.read_text().count("#") == CONFIG.read_text().count("#")
        out[tool] = res
    return out


def _namespace_ok() -> bool:
    if shutil.which("unshare") is None:
        return False
    r = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs tmpfs /mnt"],
                       capture_output=True)
    return r.returncode == 0


NAMESPACE = _namespace_ok()


def in_namespace(kind: str) -> dict:
    with tempfile.TemporaryDirectory() as d:
        r = subprocess.run(["unshare", "-rm", sys.executable, __file__, kind, d],
                           capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)


needs_ns = pytest.mark.skipif(not NAMESPACE, reason="needs unshare -rm and tmpfs mounts")


@needs_ns
@pytest.mark.parametrize("kind,reason", [("enospc", "No space left on device"),
                                         ("readonly", "Read-only file system")])
def test_write_error_is_one_line_and_keeps_the_config(kind, reason):
    for tool, res in in_namespace(kind).items():
        lines = res["stderr"].splitlines()
        assert res["rc"] == 2, (tool, res)
        assert len(lines) == 1 and lines[0].startswith("error: ") and reason in lines[0], \
            (tool, res["stderr"])
        assert "robot.toml" in lines[0] and "unchanged" in lines[0]
        assert res["unchanged"], (tool, "config modified")
        assert not [f for f in res["files"] if f.endswith(".tmp")], (tool, res["files"])


@needs_ns
@pytest.mark.parametrize("kind", ["bind", "symlink"])
def test_mount_point_and_symlink_targets_are_written(kind):
    g = still_csv(Path(tempfile.mkdtemp()) / "g.csv")
    want = -g.mean(axis=0)
    for tool, res in in_namespace(kind).items():
        assert res["rc"] == 0, (tool, res["stderr"])
        assert "Traceback" not in res["stderr"]
        assert not res["unchanged"], (tool, "the real config was not updated")
        assert np.allclose(res["gyro_offset"], want, atol=1e-6), (tool, res["gyro_offset"])
        assert res["comments_kept"]
        if kind == "symlink":
            assert res["is_symlink"], (tool, "the link was replaced by a plain file")
        assert res["files"] == ["robot.toml"], (tool, res["files"])


@pytest.mark.parametrize("tool", ["codegen", "host"])
def test_permission_error_in_process(tmp_path, monkeypatch, tool):
    """EACCES (a directory the user may not write; simulated: root ignores file modes)."""
    target = tmp_path / "robot.toml"
    shutil.copy(CONFIG, target)
    csv = tmp_path / "still.csv"
    still_csv(csv)
    before = target.read_bytes()

    def denied(*a, **k):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
    monkeypatch.setattr(tempfile, "mkstemp", denied)
    argv = commands(csv, target)[tool][3:]
    if tool == "codegen":
        from codegen.__main__ import main
    else:
        from host.__main__ import main
    err = io.StringIO()
    with redirect_stdout(io.StringIO()), redirect_stderr(err):
        rc = main(argv)
    assert rc == 2
    assert len(err.getvalue().splitlines()) == 1 and "Permission denied" in err.getvalue()
    assert target.read_bytes() == before and sorted(os.listdir(tmp_path)) == ["robot.toml",
                                                                              "still.csv"]


if __name__ == "__main__":          # inside `unshare -rm`: python this_file KIND WORKDIR
    sys.path.insert(0, str(ROOT))
    print(json.dumps(scenario(sys.argv[1], Path(sys.argv[2]))))
