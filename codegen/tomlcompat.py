"""The one TOML reader of the project: the standard library's ``tomllib`` (Python >= 3.11), else
the ``tomli`` backport (a dependency on Python 3.10 only, same API). Every module reads TOML with

    from codegen.tomlcompat import tomllib

(tests/test_packaging.py checks that no other module imports ``tomllib`` or ``tomli`` itself).
"""
from __future__ import annotations

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

__all__ = ["tomllib"]
