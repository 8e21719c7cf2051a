"""The fuzzing of issue #13 item 11: the structure-aware harness (fuzz/fuzz_commands.c) reaches
the command validation of protocol.c that whole-frame fuzzing never reached (too many segments,
count mismatch, non-finite values, bad SPIN arguments), `make fuzz` reports the branch coverage
of protocol.c, and the differential check (fuzz/differential.py) finds C and Python agreeing on
the corpora - and notices when they do not."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from codegen import protocol as spec
from host.link import framing
from host.link.codec import pack

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "fuzz"))

import differential  # noqa: E402
import seed_corpus  # noqa: E402
import summary  # noqa: E402

HAVE_CLANG = all(shutil.which(t) for t in ("clang", "llvm-profdata", "llvm-cov"))


def seed_streams() -> list[bytes]:
    """Wire streams of the seed messages: each alone, all together, and damaged variants."""
    frames = [framing.frame(*pack(name, **fields)) for name, fields in seed_corpus.SAMPLES.items()]
    whole = b"".join(frames)
    damaged = bytearray(whole)
    for i in range(3, len(damaged), 17):
        damaged[i] ^= 0x24
    return frames + [whole, bytes(damaged), whole[: len(whole) // 3] + b"\x00" + whole,
                     b"\x01" * 300 + b"\x00" + whole]


def test_differential_agrees_on_the_seed_streams():
    c = differential._C()
    for data in seed_streams():
        assert differential.compare(data, c) == [], data.hex()


def test_differential_detects_a_python_decoder_that_differs(monkeypatch):
    """The comparison can fail: a Python decoder that miscounts, or a codec that reads a field
    from the wrong place, is reported."""
    c = differential._C()
    data = b"".join(seed_streams()[-3:])
    original = framing.Decoder._finish

    def miscount(self):
        got = original(self)
        if got is None and self.crc_errors:
            self.crc_errors -= 1
            self.malformed += 1
        return got
    monkeypatch.setattr(framing.Decoder, "_finish", miscount)
    assert any("counters differ" in p for p in differential.compare(data, c))
    monkeypatch.undo()

    real_unpack = differential.unpack

    def shifted(t, payload):
        p = real_unpack(t, payload)
        if p.name == "SET_CALIBRATION":
            p.fields["mag_hard_iron"] = tuple(x + 1.0 for x in p.fields["mag_hard_iron"])
        return p
    monkeypatch.setattr(differential, "unpack", shifted)
    calib = framing.frame(*pack("SET_CALIBRATION", **seed_corpus.SAMPLES["SET_CALIBRATION"]))
    assert any("SET_CALIBRATION.mag_hard_iron" in p for p in differential.compare(calib, c))


def test_command_records_follow_the_generated_message_table():
    """The harness picks messages from PROTO_MSG_LIST; the seed records index the same table,
    which the header renders in the order of codegen.protocol.MESSAGES."""
    header = (ROOT / "firmware" / "generated" / "protocol_msgs.h").read_text()
    table = re.findall(r"^\s+X\((\w+), (0x[0-9A-F]+),", header, re.M)
    assert [n for n, _ in table] == [m.name for m in spec.MESSAGES]
    rec = seed_corpus.record("SPIN")
    assert spec.MESSAGES[rec[0]].name == "SPIN" and len(rec) == 3 + spec.BY_NAME["SPIN"].base_len


def test_firmware_seeds_frame_the_messages_they_name(tmp_path):
    """fuzz_firmware.c picks OP_FRAME's message by its index in PROTO_MSG_LIST, the order of
    spec.MESSAGES: the seeds' frame ops name the message and carry its base length."""
    seed_corpus.firmware_corpus(tmp_path)
    data = (tmp_path / "seed_start_run").read_bytes()
    assert data[0] == 0                                                  # default configuration
    # OP_FRAME HELLO_REQ (opens the signing session), OP_POLL, then OP_FRAME START (signed)
    assert data[1] == 1 and spec.MESSAGES[data[2]].name == "HELLO_REQ" and data[3] == 0
    at = 4 + spec.BY_NAME["HELLO_REQ"].base_len
    assert data[at] == 4                                                 # OP_POLL
    assert data[at + 1] == 1 and spec.MESSAGES[data[at + 2]].name == "START"
    assert data[at + 3] == 0 and len(data) >= at + 4 + spec.BY_NAME["START"].base_len
    assert len(list(tmp_path.iterdir())) >= 8


def _coverage_doc(percent: dict[str, tuple[int, int]]) -> dict:
    """An `llvm-cov export -summary-only` document with the given (covered, count) branches."""
    files = []
    for name, (covered, count) in percent.items():
        entry = {"covered": covered, "count": count, "percent": 100.0 * covered / count}
        files.append({"filename": f"/x/firmware/core/src/{name}",
                      "summary": {"branches": entry, "lines": dict(entry), "regions": dict(entry),
                                  "functions": dict(entry)}})
    return {"data": [{"files": files, "totals": {}}], "type": "llvm.coverage.json.export"}


def _fake_run(out: Path, protocol=(272, 280), frame=(57, 58), frame_functions=(6, 6)) -> None:
    """The logs and coverage export of a run (6 functions per file, frame_functions of
    proto_frame.c reached)."""
    out.mkdir(parents=True, exist_ok=True)
    stats = "stat::number_of_executed_units: {}\nstat::average_exec_per_sec: 1\n"
    (out / "fuzz_decoder-0.log").write_text("#2\tINITED cov: 1\n" + stats.format(4000000))
    (out / "fuzz_decoder-1.log").write_text(stats.format(3500000))
    (out / "fuzz_commands-0.log").write_text(stats.format(2000000))
    # a process that died before its final stats: its last progress line counts
    (out / "fuzz_firmware-0.log").write_text("#1024\tpulse  cov: 9\n#524288\tNEW    cov: 10\n"
                                             "==1== ERROR: libFuzzer: deadly signal\n")
    # the shell's `times` after each process: its children's user and system CPU time
    for name, cpu in (("fuzz_decoder-0", "1m30.50s 0m9.50s"), ("fuzz_decoder-1", "1m40.00s 0m0.00s"),
                      ("fuzz_commands-0", "0m50.00s 0m0.00s"), ("fuzz_firmware-0", "0m8.00s 0m0.00s")):
        (out / f"{name}.cpu").write_text(f"0m0.01s 0m0.00s\n{cpu}\n")
    doc = _coverage_doc({"protocol.c": protocol, "proto_frame.c": frame, "fw_app.c": (100, 138)})
    for f in doc["data"][0]["files"]:
        covered, count = frame_functions if f["filename"].endswith("/proto_frame.c") else (6, 6)
        f["summary"]["functions"] = {"covered": covered, "count": count,
                                     "percent": 100.0 * covered / count}
    (out / "coverage.json").write_text(json.dumps(doc))


def test_summary_counts_executions_crashes_and_coverage(tmp_path):
    """fuzz/summary.py: executions summed over the processes of each harness (a process that
    crashed counts up to its last progress line), crash artifacts counted, coverage per file."""
    _fake_run(tmp_path, frame_functions=(5, 6))
    (tmp_path / "fuzz_firmware-crash-0123abcd").write_bytes(b"\x01")
    s = summary.build(tmp_path, 600, 2, 798.0, "9.0 8.0 7.0", "-O2", soak=True, fuzz_s=598.0)
    assert s["harnesses"]["fuzz_decoder"]["executions"] == 7500000
    assert s["harnesses"]["fuzz_decoder"]["processes"] == 2
    assert s["harnesses"]["fuzz_firmware"]["executions"] == 524288
    assert s["harnesses"]["fuzz_firmware"]["crashes"] == 1
    assert s["total_executions"] == 7500000 + 2000000 + 524288 and s["crashes"] == 1
    assert s["harnesses"]["fuzz_decoder"]["cpu_s"] == 200.0
    assert s["harnesses"]["fuzz_decoder"]["executions_per_cpu_s"] == 37500
    assert s["total_cpu_s"] == 258.0
    assert summary.cpu_seconds("0m0.00s 0m0.00s\n") is None     # no children line
    assert s["coverage"]["protocol.c"]["branches"] == {"covered": 272, "count": 280,
                                                       "percent": 97.14}
    lines = summary.report(s)
    # the line format tests and users read (the same as make fuzz printed before)
    assert any(re.fullmatch(r"fuzz: coverage of proto_frame\.c: branches 57/58 \(98\.3 %\), "
                            r"lines 57/58 \(98\.3 %\), regions 57/58 \(98\.3 %\), "
                            r"functions 5/6", ln)
               for ln in lines), lines
    assert "fuzz: fuzz_decoder: 7500000 executions in 2 process(es) using 200 s of CPU (37500 " \
           "executions per CPU second), 0 crash(es)" in lines
    assert re.search(r"total 10024288 executions, 1 crash\(es\) in 598 s of fuzzing using 258 s "
                     r"of CPU, 798 s wall clock .*load average 9\.0 8\.0 7\.0 at the start",
                     lines[-1]), lines[-1]
    bad = summary.verdict(s, 95.0, 10_000_000)
    assert any("crash artifact" in r for r in bad)
    assert "proto_frame.c: 1 function(s) never reached" in bad


def test_soak_summary_fails_below_the_coverage_bound_and_writes_json(tmp_path, capsys):
    """The soak's verdict: 0 with no crash and both protocol files >= the bound (summary.json
    written with the figures), 1 when one file is below it or the executions are too few, 2
    for a directory that does not exist."""
    good, low = tmp_path / "good", tmp_path / "low"
    _fake_run(good)
    _fake_run(low, frame=(50, 58))
    args = ["--seconds", "600", "--jobs", "2", "--soak", "--min-branches", "95"]
    assert summary.main([str(good), *args]) == 0
    written = json.loads((good / "summary.json").read_text())
    assert written["mode"] == "soak" and written["failures"] == []
    assert written["total_executions"] == 10024288 and written["jobs"] == 2
    assert summary.main([str(low), *args]) == 1
    assert "proto_frame.c: branch coverage 86.2 % is below 95.0 %" in capsys.readouterr().err
    assert summary.main([str(good), *args, "--min-executions", "20000000"]) == 1
    assert summary.main([str(tmp_path / "missing"), *args]) == 2


def test_run_sh_refuses_a_bad_duration():
    """A duration that is not a whole number of seconds is a user mistake: exit 2 and a one-line
    reason, before anything is built."""
    r = subprocess.run(["sh", str(ROOT / "fuzz" / "run.sh"), "--soak", "10min"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "whole number of seconds" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_CLANG, reason="needs clang, llvm-profdata and llvm-cov")
def test_make_fuzz_reaches_the_validation_branches_and_reports_coverage(tmp_path):
    # the builds shared with make fuzz (build/fuzz; rebuilt when any input changed)
    env = dict(os.environ, FUZZ_OUT=str(tmp_path / "fuzz"), FUZZ_BUILD=str(ROOT / "build" / "fuzz"),
               PY=sys.executable)
    r = subprocess.run(["sh", str(ROOT / "fuzz" / "run.sh"), "6"], capture_output=True,
                       text=True, cwd=ROOT, env=env, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = r.stdout
    counts = dict(re.findall(r"^  (.+): (\d+)$", out, re.M))
    for reason in ("LOAD_TRAJECTORY too many segments", "LOAD_TRAJECTORY count mismatch",
                   "LOAD_TRAJECTORY non-finite", "SPIN non-finite", "SPIN w = 0",
                   "SPIN duration out of (0, longest_run_s]", "SET_CALIBRATION non-finite",
                   "REINIT non-finite", "LOAD_TRAJECTORY accepted", "SPIN accepted"):
        assert int(counts.get(reason, 0)) > 0, f"{reason} never reached:\n{out}"
    m = re.search(r"coverage of protocol\.c: branches (\d+)/(\d+) \(([\d.]+) %\)", out)
    assert m, out
    assert float(m.group(3)) >= 80.0, m.group(0)
    assert "fuzz_decoder:" in out and "fuzz_commands:" in out and "fuzz_firmware:" in out
    # branch coverage per file, the firmware application and its drivers included (issue 20)
    for name in ("protocol.c", "proto_frame.c", "fw_app.c", "roboteq.c", "ringbuf.c", "hc06.c"):
        m = re.search(rf"coverage of {re.escape(name)}: branches (\d+)/(\d+)", out)
        assert m and int(m.group(1)) > 0, f"{name}: no coverage line\n{out}"
    assert re.search(r"differential: \d+ inputs, \d+ frames: the C and the Python decoder agree",
                     out), out
    # the signature check reached on the firmware's path (issue 20), both ways
    for reason in ("signed frame accepted", "unsigned frame refused", "replayed frame refused",
                   "foreign-key frame refused"):
        assert int(counts.get(reason, 0)) > 0, f"{reason} never reached:\n{out}"
    s = json.loads((tmp_path / "fuzz" / "summary.json").read_text())
    assert s["mode"] == "smoke" and s["crashes"] == 0 and s["total_executions"] > 0
    assert set(s["coverage"]) >= {"protocol.c", "proto_frame.c", "fw_app.c"}
