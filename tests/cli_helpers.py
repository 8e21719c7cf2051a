"""Helpers the CLI tests share: a scratch copy of the shipped config, its [calibration], and a
`python -m host ... --json` run through host.__main__.main."""
from __future__ import annotations

import json
import shutil
from codegen.tomlcompat import tomllib
from pathlib import Path

from host.__main__ import main

CONFIG = Path(__file__).resolve().parent.parent / "codegen" / "robot.toml"


def copy_config(folder: Path) -> Path:
    p = Path(folder) / "robot.toml"
    shutil.copy(CONFIG, p)
    return p


def calibration_of(path) -> dict:
    return tomllib.loads(Path(path).read_text())["calibration"]


def run_json(argv, capsys) -> dict:
    assert main(argv + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)
