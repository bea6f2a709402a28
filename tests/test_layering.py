"""Each package imports in a fresh interpreter without pulling in what it must not (DESIGN.md)."""

import subprocess
import sys

import pytest

FORBIDDEN = {
    "sim": ["textual", "zenoh", "can", "rerun", "pandas", "cantools"],
    "analysis": ["textual", "zenoh", "can", "rerun"],
    "hw": ["textual", "zenoh", "rerun"],
    "link": ["textual", "rerun"],
}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_does_not_import_forbidden_modules(package: str) -> None:
    code = (
        "import importlib, pkgutil, sys\n"
        f"pkg = importlib.import_module({package!r})\n"
        "for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
        "    importlib.import_module(m.name)\n"
        f"bad = [m for m in {FORBIDDEN[package]!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{package} imports {out.stdout.strip()}"
