"""The design hash (DESIGN_INPUT_HASH, the firmware's boot hash and every header's banner) covers
the canonical form of the tables the firmware is built from, not the bytes of robot.toml: a new
simulation seed, a host link setting, a comment or key order leave the headers current; any value
the firmware is built from changes the hash and makes ``codegen --check`` fail (issue 12 item 17).
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from codegen.__main__ import main
from codegen.config import load_config

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "codegen" / "robot.toml"
GENERATED = ROOT / "firmware" / "generated"
TEXT = CONFIG.read_text()


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    """robot.toml with the one line ``old`` replaced (same file name: the banner names it)."""
    assert TEXT.count(old) == 1, old
    p = tmp_path / "robot.toml"
    p.write_text(TEXT.replace(old, new))
    return p


def _boot_hash() -> str:
    text = (GENERATED / "design_info.h").read_text()
    return re.search(r'#define DESIGN_INPUT_HASH "([0-9a-f]{16})"', text).group(1)


HOST_ONLY = [
    ("seed = 1 ", "seed = 7 "),                                         # sim.seed
    ("retries = 3 ", "retries = 5 "),                                   # link.retries (host side)
    ("[lqr]\n", "[lqr]\n# a new comment line\n"),                      # a comment
    ("seed = 1                        # default noise seed", "seed = 1  # reworded"),
]

FIRMWARE = [
    ("q_diag = [1.0, 50.0, 0.0]", "q_diag = [1.0, 40.0, 0.0]"),         # an LQR weight
    ("link_timeout_ms = 500 ", "link_timeout_ms = 600 "),               # board: built into firmware
]


@pytest.mark.parametrize("old,new", HOST_ONLY, ids=["sim.seed", "link.retries", "comment",
                                                   "comment-text"])
def test_host_only_change_keeps_hash_and_headers(tmp_path, capsys, old, new):
    p = _variant(tmp_path, old, new)
    assert load_config(p).input_hash == load_config(CONFIG).input_hash == _boot_hash()
    assert main(["--check", "--config", str(p), "--out", str(GENERATED)]) == 0, \
        capsys.readouterr().err


@pytest.mark.parametrize("old,new", FIRMWARE, ids=["lqr.q_diag", "board.link_timeout_ms"])
def test_firmware_change_changes_hash_and_fails_check(tmp_path, capsys, old, new):
    p = _variant(tmp_path, old, new)
    h = load_config(p).input_hash
    assert h != load_config(CONFIG).input_hash
    assert main(["--check", "--config", str(p), "--out", str(GENERATED)]) == 1
    assert "out of date" in capsys.readouterr().err


def test_key_order_and_number_spelling_do_not_matter(tmp_path):
    p = _variant(tmp_path, "seed = 1 ", "seed = 1 ")
    text = p.read_text()
    # [lqr]'s first key moved below the others and 50.0 written as 5e1: the same tables.
    m = re.search(r"\[lqr\]\n(#[^\n]*\n)*(q_diag = [^\n]*\n)", text)
    line = m.group(2)
    text = text.replace(line, "", 1).replace("[klancar]", line.replace("50.0", "5e1") + "[klancar]", 1)
    # moving q_diag below the other [lqr] keys keeps it in [lqr] (the next table is [klancar])
    assert text.index("q_diag") < text.index("[klancar]")
    p.write_text(text)
    assert load_config(p).input_hash == load_config(CONFIG).input_hash
