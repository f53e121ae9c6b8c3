"""The wheel: one abi3 build for every CPython from 3.10, with a manylinux tag, that installs and
plans where no Rust toolchain is on PATH."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="manylinux")
def test_the_wheel_is_abi3_manylinux_and_runs_without_rust(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    # The README's build command; it reuses the compiled crate in target/.
    subprocess.run([sys.executable, "-m", "maturin", "build", "--release", "--out", str(dist)], cwd=ROOT, check=True, capture_output=True)
    (wheel,) = dist.glob("*.whl")
    assert "-cp310-abi3-manylinux_" in wheel.name, wheel.name
    shown = subprocess.run([sys.executable, "-m", "auditwheel", "show", str(wheel)], capture_output=True, text=True, check=True)
    assert "is consistent with the\nfollowing platform tag" in shown.stdout or "is consistent with" in shown.stdout, shown.stdout
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([str(venv / "bin" / "pip"), "install", "--quiet", str(wheel)], check=True, capture_output=True)
    # No cargo or rustc anywhere on PATH, and a working folder outside the source tree.
    path = os.pathsep.join(
        [str(venv / "bin"), *(p for p in os.environ.get("PATH", "").split(os.pathsep) if p and not (Path(p) / "cargo").exists())]
    )
    assert shutil.which("cargo", path=path) is None and shutil.which("rustc", path=path) is None
    env = {**os.environ, "PATH": path}
    env.pop("PYTHONPATH", None)
    demo = subprocess.run(["fsto", "demo"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert demo.returncode == 0 and "status: success" in demo.stdout, demo.stdout + demo.stderr
    version = subprocess.run(["fsto", "--version"], cwd=tmp_path, env=env, capture_output=True, text=True, check=True)
    assert version.stdout.strip() == "fsto 0.1.0"
    where = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import fsto; print(fsto.__file__)"], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert str(venv) in where.stdout
