"""Packaging: the version written once, the SPDX licence, and a wheel that works without the repository.

The wheel test builds a wheel of this checkout (no dependencies, no network), installs it into a fresh virtual
environment that borrows the test environment's third-party packages, and runs it from a folder outside the
repository: the shipped data (instances, TOP files, city points) and GRIP's weights must be found from the wheel,
not from an editable install.
"""

from __future__ import annotations

import importlib.metadata
import os
import site
import subprocess
import sys
import sysconfig
import textwrap
import tomllib
import zipfile
from pathlib import Path

import pytest

import mssbcr

ROOT = Path(__file__).resolve().parents[1]


def test_version_is_written_once_and_the_licence_is_spdx():
    assert importlib.metadata.version("mssbcr") == mssbcr.__version__
    meta = importlib.metadata.metadata("mssbcr")
    assert meta["License-Expression"] == "MIT"
    text = (ROOT / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in text and "\nversion =" not in text.split("[tool.setuptools.dynamic]")[0]


def test_every_package_is_listed_and_the_data_travels_as_package_data():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "data-files" not in cfg  # deprecated in setuptools; instances/ is the package mssbcr.instances
    listed = set(cfg["packages"])
    code = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for root in ("mssbcr", "solvers")
        for p in (ROOT / root).rglob("__init__.py")
    }
    assert {p for p in listed if not p.startswith("mssbcr.instances")} == code, "pyproject's packages list"
    folders = [ROOT / "instances", *(ROOT / "instances").rglob("*")]
    data = {
        ".".join(("mssbcr", *d.relative_to(ROOT).parts)) for d in folders if d.is_dir() and "__pycache__" not in d.parts
    }
    assert {p for p in listed if p.startswith("mssbcr.instances")} == data
    assert cfg["package-dir"] == {"mssbcr.instances": "instances"}


_CHECK = textwrap.dedent("""
    import sys, mssbcr
    from pathlib import Path
    assert "site-packages" in mssbcr.__file__, mssbcr.__file__
    data = mssbcr.datasets.data_dir()
    assert not str(data).startswith(sys.argv[1]), data  # not the checkout
    assert data == Path(mssbcr.__file__).parent / "instances", data  # the package data
    tops = sorted((data / "top" / "chao1996").glob("p*.txt"))
    inst = mssbcr.read_instance(tops[0])
    ex = sorted((data / "examples").glob("*.json"))
    res = mssbcr.solve(ex[0], method="greedy")
    assert res.feasible
    assert mssbcr.generators.cities()
    from solvers.grip.checkpoint import resolve_checkpoint
    assert resolve_checkpoint(None).is_file()
    print("OK", len(tops), data)
""")


@pytest.mark.slow
def test_a_wheel_install_finds_its_data_outside_the_repository(tmp_path):
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = next(wheels.glob("mssbcr-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    target = Path(
        subprocess.run(
            [py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    # install the wheel by hand, as pip lays it out (pip itself, run from this environment, would first
    # uninstall this environment's mssbcr): packages into site-packages, <name>.data/data/ under the prefix
    with zipfile.ZipFile(wheel) as zf:
        for name in zf.namelist():
            head, _, rest = name.partition("/")
            if head.endswith(".data"):
                kind, _, inner = rest.partition("/")
                dest = (venv if kind == "data" else target) / inner
            else:
                dest = target / name
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_bytes(zf.read(name))
    # the third-party packages come from the test environment; its editable mssbcr does not (.pth files in a
    # folder named by another .pth are not processed)
    deps = sysconfig.get_paths()["purelib"]
    (target / "borrowed.pth").write_text(f"{deps}\n" + "".join(f"{p}\n" for p in site.getsitepackages() if p != deps))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "MSSBCR_DATA")}
    run = subprocess.run(
        [py, "-c", _CHECK, str(ROOT)], capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env
    )
    assert run.returncode == 0 and run.stdout.startswith("OK"), run.stdout + run.stderr[-3000:]
