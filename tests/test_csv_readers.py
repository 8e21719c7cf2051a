"""Every CSV reader of host/ and codegen/ (replay, plot, calibrate mag|gyro|accel --csv, codegen
calibrate-mag|-accel|-gyro) through the one reader codegen/csvlog.py: huge fields, values at
the float64 limit, a UTF-8 BOM and gzip give one line (or the right answer), never a
traceback; replay streams in constant memory, reports gaps and glitches in the time column,
and neither replay --out nor plot leaves a partial file when the disk fills."""
import gzip
import resource
import signal
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest

from codegen import csvlog
from codegen.__main__ import main as codegen_main
from host.__main__ import main as host_main
from host.tools.monitor import PLOT_COLUMNS
from sim_helpers import ROOT

IMU = ("gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz")
EXTRA = [c for c in PLOT_COLUMNS if c not in IMU]
HEADER = ["t_s", *IMU, *EXTRA]


def _rows(n=300, seed=0):
    """A still, level IMU whose magnetometer samples a sphere (a tumble: every fit accepts it)
    plus every column `plot` draws."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.02
    g = 0.001 * rng.standard_normal((n, 3)) + [0.01, -0.02, 0.003]
    a = 0.01 * rng.standard_normal((n, 3)) + [0.05, -0.03, 9.81]
    u = rng.standard_normal((n, 3))
    m = 45.0 * u / np.linalg.norm(u, axis=1, keepdims=True) + [10.0, -5.0, 3.0]
    ext = np.zeros((n, len(EXTRA)))
    ext[:, EXTRA.index("tick")] = np.arange(n)
    ext[:, EXTRA.index("control_ran")] = 1
    ext[:, EXTRA.index("state")] = 1
    ext[:, EXTRA.index("pose_fb_x_m")] = 0.01 * np.arange(n)
    return np.column_stack([t, g, a, m, ext])


def write(path, data=None, prefix="", big=None):
    data = _rows() if data is None else data
    lines = [",".join(HEADER)] + [",".join(f"{v:.9g}" for v in r) for r in data]
    if big is not None:                      # (row, column, text) replaces one cell
        r, c, text = big
        cells = lines[r + 1].split(",")
        cells[HEADER.index(c)] = text
        lines[r + 1] = ",".join(cells)
    path.write_text(prefix + "\n".join(lines) + "\n", encoding="utf-8")
    return path


READERS = {
    "replay": lambda f, o: host_main(["replay", str(f), "--out", str(o / "est.csv")]),
    "plot": lambda f, o: host_main(["plot", str(f), "--out", str(o / "figs")]),
    "calibrate-mag": lambda f, o: host_main(["calibrate", "mag", "--csv", str(f)]),
    "calibrate-gyro": lambda f, o: host_main(["calibrate", "gyro", "--csv", str(f)]),
    "calibrate-accel": lambda f, o: host_main(["calibrate", "accel", "--csv", str(f)]),
    "codegen-mag": lambda f, o: codegen_main(["calibrate-mag", str(f)]),
    "codegen-accel": lambda f, o: codegen_main(["calibrate-accel", str(f)]),
    "codegen-gyro": lambda f, o: codegen_main(["calibrate-gyro", str(f)]),
}
# the column each reader reads (so a bad cell there must be reported)
READ_COL = {"replay": "mx", "plot": "pose_fb_x_m", "calibrate-mag": "mx", "calibrate-gyro": "gx",
            "calibrate-accel": "ax", "codegen-mag": "mx", "codegen-accel": "ax",
            "codegen-gyro": "gx"}


def one_line(err):
    lines = err.strip().splitlines()
    return len(lines) == 1 and "Traceback" not in err and len(lines[0]) < 400


@pytest.mark.parametrize("reader", sorted(READERS))
def test_bom_and_gzip_are_read(reader, tmp_path, capsys):
    f = write(tmp_path / "bom.csv", prefix="\ufeff")
    assert READERS[reader](f, tmp_path) == 0, capsys.readouterr().err
    gz = tmp_path / "log.csv.gz"
    gz.write_bytes(gzip.compress(f.read_bytes()))
    capsys.readouterr()
    assert READERS[reader](gz, tmp_path) == 0, capsys.readouterr().err


@pytest.fixture(scope="module")
def big_field_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("big")
    text = "9" * 25_000_000 + "x" * 25_000_000            # 50 MB, not a number
    return {c: write(d / f"big_{c}.csv", big=(5, c, text)) for c in set(READ_COL.values())}


@pytest.mark.parametrize("reader", sorted(READERS))
def test_a_50_mb_field_is_one_line(reader, big_field_log, tmp_path, capsys):
    rc = READERS[reader](big_field_log[READ_COL[reader]], tmp_path)
    err = capsys.readouterr().err
    assert rc == 2 and one_line(err), err[:500]
    assert ":7" in err or "line 7" in err            # header line 1, the bad cell on line 7
    assert "not a number" in err and "50000000 characters" in err


@pytest.mark.parametrize("reader", sorted(READERS))
@pytest.mark.parametrize("value", ["1e308", "-1e308"])
def test_float64_extremes_are_a_clear_error_or_a_warning(reader, value, tmp_path, capsys):
    f = write(tmp_path / "huge.csv", big=(5, READ_COL[reader], value))
    rc = READERS[reader](f, tmp_path)
    err = capsys.readouterr().err
    assert "LinAlgError" not in err and "Traceback" not in err
    if reader == "plot":            # drawn without the value, and said so
        assert rc == 0 and "out-of-range" in err and "pose_fb_x_m" in err
    else:
        assert rc == 2 and one_line(err) and "float32 range" in err and value in err


def test_plot_refuses_an_all_nan_log_and_names_empty_columns(tmp_path, capsys):
    data = _rows()
    nan = data.copy()
    nan[:, len(IMU) + 1:] = np.nan
    assert host_main(["plot", str(write(tmp_path / "nan.csv", nan)), "--out",
                      str(tmp_path / "f1")]) == 2
    err = capsys.readouterr().err
    assert one_line(err) and "nothing to plot" in err
    part = data.copy()
    part[:, HEADER.index("e_y_m")] = np.nan
    assert host_main(["plot", str(write(tmp_path / "part.csv", part)), "--out",
                      str(tmp_path / "f2")]) == 0
    assert "e_y_m" in capsys.readouterr().err


@pytest.mark.parametrize("step, needle", [(3600.0, "longer than 3x"), (2e-11, "shorter than 1/3")])
def test_replay_reports_a_gap_or_a_glitch_in_time(step, needle, tmp_path, capsys):
    data = _rows()
    data[150:, 0] = data[149, 0] + step + (data[150:, 0] - data[150, 0])
    f = tmp_path / "gap.csv"
    f.write_text(",".join(HEADER) + "\n" + "\n".join(",".join(f"{v:.12g}" for v in r)
                                                     for r in data) + "\n")
    assert host_main(["replay", str(f), "--out", str(tmp_path / "e.csv")]) == 0
    err = capsys.readouterr().err
    assert needle in err and "line 152" in err          # the first sample after the step


def test_replay_streams_in_constant_memory(tmp_path, monkeypatch):
    """Peak traced memory of a whole replay must not grow with the log's length (chunks of
    1,000 lines here; 65,536 by default)."""
    monkeypatch.setattr(csvlog, "CHUNK_ROWS", 1000)
    rng = np.random.default_rng(3)
    peaks = []
    for n in (8_000, 32_000):
        data = np.zeros((n, 10))
        data[:, 0] = np.arange(n) * 0.02
        data[:, 1:4] = 0.01 * rng.standard_normal((n, 3))
        data[:, 6] = 9.81
        data[:, 7], data[:, 9] = 20.0, -40.0
        f = tmp_path / f"long{n}.csv"
        f.write_text("t_s,gx,gy,gz,ax,ay,az,mx,my,mz\n" +
                     "\n".join(",".join(f"{v:.6g}" for v in r) for r in data) + "\n")
        del data
        tracemalloc.start()
        try:
            assert host_main(["replay", str(f), "--out", str(tmp_path / "e.csv")]) == 0
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
        assert sum(1 for _ in open(tmp_path / "e.csv")) == n + 1
    # 4x the samples: a reader holding the log would need ~4x (32,000 rows x 10 x 8 B alone is
    # 2.6 MB); the streaming one the same peak
    assert peaks[1] < 1.3 * peaks[0] + 200_000, peaks


def _limited(cmd, limit_bytes):
    """Run cmd with RLIMIT_FSIZE: any write past limit_bytes fails with EFBIG, as a full disk
    fails with ENOSPC."""
    def pre():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300,
                          preexec_fn=pre)


def test_replay_out_is_whole_or_absent_when_the_disk_fills(tmp_path):
    data = _rows(3000)
    f = write(tmp_path / "log.csv", data)
    out = tmp_path / "out" / "est.csv"
    out.parent.mkdir()
    r = _limited([sys.executable, "-m", "host", "replay", str(f), "--out", str(out)], 50_000)
    assert r.returncode == 2 and one_line(r.stderr) and "--out" in r.stderr, r.stderr
    assert list(out.parent.iterdir()) == []              # no partial file, no temporary
    out.write_text("previous result\n")                  # an earlier result survives
    r = _limited([sys.executable, "-m", "host", "replay", str(f), "--out", str(out)], 50_000)
    assert r.returncode == 2 and out.read_text() == "previous result\n"
    r = subprocess.run([sys.executable, "-m", "host", "replay", str(f), "--out", "/dev/full"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and one_line(r.stderr) and "No space left" in r.stderr


def test_plot_leaves_no_partial_png_when_the_disk_fills(tmp_path, monkeypatch, capsys):
    """A full disk as savefig meets it: the PNG file is created, then the write fails."""
    import errno

    from matplotlib.figure import Figure

    def full_disk(self, fname, *a, **kw):
        with open(fname, "wb") as fh:
            fh.write(b"\x89PNG")
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", full_disk)
    f = write(tmp_path / "log.csv")
    out = tmp_path / "figs"
    assert host_main(["plot", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert one_line(err) and "No space left" in err
    assert [p.name for p in out.iterdir()] == []        # no partial PNG, no temporary


def test_codegen_reader_does_not_import_host():
    code = ("import sys, codegen.csvlog, codegen.calibration; "
            "sys.exit(any(m == 'host' or m.startswith('host.') for m in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0


def test_bulk_and_row_by_row_parsing_agree(tmp_path):
    """The loadtxt fast path and the csv/float() path give the same numbers, also for cells
    only float() accepts (quotes, underscores) and with blank and comment lines between."""
    f = tmp_path / "x.csv"
    f.write_text("# comment\n a , b \n1.5,2\n\n# more\n\"3\",4_0\n,,\n-1e-3, +7\n")
    lines, data, cols = csvlog.read_columns(f, ["a", "b"])
    assert cols == ["a", "b"] and lines.tolist() == [3, 6, 8]
    np.testing.assert_array_equal(data, [[1.5, 2.0], [3.0, 40.0], [-1e-3, 7.0]])
    rd = csvlog.CsvReader(f, ["a", "b"])
    rows = rd._parse_rows(np.array([3, 8]), ["1.5,2\n", "-1e-3, +7\n"])
    rd.close()
    np.testing.assert_array_equal(rows, [[1.5, 2.0], [-1e-3, 7.0]])


def test_out_onto_a_mount_point_is_copied_in_place(tmp_path, monkeypatch, capsys):
    """A bind-mounted --out file cannot be renamed over (EXDEV/EBUSY): its content is
    replaced instead, and no temporary is left."""
    import errno
    import os

    from host import outfile

    def no_rename(src, dst):
        raise OSError(errno.EXDEV, "Invalid cross-device link")

    monkeypatch.setattr(outfile.os, "replace", no_rename)
    out = tmp_path / "est.csv"
    out.write_text("x" * 10_000_000)                # longer than the result: truncated
    f = write(tmp_path / "log.csv")
    assert host_main(["replay", str(f), "--out", str(out)]) == 0, capsys.readouterr().err
    text = out.read_text()
    assert text.startswith("t_s,roll,") and len(text.splitlines()) == 301 and "xx" not in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["est.csv", "log.csv"]


def test_plot_thinning_keeps_extremes_steps_and_gaps():
    from host.tools.plots import envelope_index, thin

    n = 100_000
    rng = np.random.default_rng(2)
    y = rng.standard_normal(n)
    y[12_345] = 50.0                                       # a one-sample spike
    z = np.where(np.arange(n) > 70_000, 1.0, 0.0)          # a step
    z[80_000:80_010] = np.nan                              # a gap
    ix = envelope_index([y, z])
    assert len(ix) < n / 10 and ix[0] == 0 and ix[-1] == n - 1
    assert 12_345 in ix and y[ix].max() == 50.0 and y[ix].min() == y.min()
    assert np.isnan(z[ix]).any() and set(np.unique(z[ix][~np.isnan(z[ix])])) == {0.0, 1.0}
    assert np.array_equal(envelope_index([y[:5000]]), np.arange(5000))   # short: whole
    mask = np.arange(n) % 5 == 0
    assert np.all(mask[thin(mask, [y])])


def test_replay_and_calibrate_load_only_what_they_use(tmp_path):
    """Issue 14: replay and calibrate --csv never import python-control, scipy.signal or
    matplotlib (1.4 s of CPU before), and the outputs are still written."""
    f = write(tmp_path / "log.csv")
    code = ("import sys; from host.__main__ import main; rc = main(sys.argv[1:]); "
            "bad = [m for m in ('control', 'scipy.signal', 'matplotlib') if m in sys.modules]; "
            "print(rc, bad)")
    for args in (["replay", str(f), "--out", str(tmp_path / "e.csv")],
                 ["calibrate", "gyro", "--csv", str(f)]):
        r = subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, capture_output=True,
                           text=True, timeout=300)
        assert r.stdout.strip().splitlines()[-1] == "0 []", (args, r.stdout, r.stderr)
    assert (tmp_path / "e.csv").stat().st_size > 0
