"""`pip install --no-build-isolation .` (pyproject.toml, setup.py) into a virtual environment that
sees Debian's torch (`--system-site-packages`): the package imports from a folder outside the
tree, samples a trained run, and `python -m motionspace` / the installed `motionspace` script run
the CLI. The install packages what the test build's CMake tree holds (MOTIONSPACE_CMAKE_BUILD_DIR,
MOTIONSPACE_PIP_NO_BUILD: other tests use that tree meanwhile); a fresh tree's configure line,
which a first install runs, is run on its own."""
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch.utils

SOURCE = Path(os.environ.get("MOTIONSPACE_SOURCE_DIR", Path(__file__).resolve().parents[2]))
CLI = os.environ.get("MOTIONSPACE_CLI", "")


def setup_module_functions():
    """setup.py's functions, without running setup()."""
    spec = importlib.util.spec_from_file_location("motionspace_setup", SOURCE / "setup.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def clean_env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "MOTIONSPACE_CLI", "MOTIONSPACE_CMAKE_BUILD_DIR")}
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    build_dir = Path(CLI).resolve().parent if CLI else None
    if build_dir is None or not (build_dir / "CMakeCache.txt").is_file():
        pytest.skip("needs MOTIONSPACE_CLI in a configured CMake build tree (ctest sets it)")
    root = tmp_path_factory.mktemp("pip")
    env_dir = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(env_dir)], check=True)
    python = env_dir / "bin" / "python"
    r = subprocess.run([str(python), "-m", "pip", "install", "--no-build-isolation", "--no-index", "--no-cache-dir", str(SOURCE)],
                       env=clean_env(MOTIONSPACE_CMAKE_BUILD_DIR=str(build_dir), MOTIONSPACE_PIP_NO_BUILD="1"), cwd=root, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return env_dir


def test_the_installed_package_imports_from_anywhere_and_samples(venv, run_dir, tmp_path):
    script = ("import sys, motionspace as ms\n"
              "space = ms.MotionSpace.load(sys.argv[1])\n"
              "m = space.sample(2, seed=3)\n"
              "print(ms.__file__)\n"
              "print(list(m['theta'].shape), ms.__version__)\n")
    r = subprocess.run([str(venv / "bin" / "python"), "-c", script, str(run_dir)], env=clean_env(), cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    where, shape = r.stdout.split("\n")[:2]
    assert where.startswith(str(venv)), f"imported {where}, not the installed package"
    assert shape.startswith("[2, ") and shape.endswith(", 24, 6] 0.1.0"), shape


def test_python_m_motionspace_and_the_script_run_the_cli(venv, run_dir, tmp_path):
    r = subprocess.run([str(venv / "bin" / "python"), "-m", "motionspace", "sample", "--model", str(run_dir), "--count", "1", "--no-glb",
                        "--out", str(tmp_path / "cli")], env=clean_env(), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "cli" / "sample_000.npz").is_file()
    r = subprocess.run([str(venv / "bin" / "motionspace"), "--version"], env=clean_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "motionspace 0.1.0", r.stdout + r.stderr
    r = subprocess.run([str(venv / "bin" / "motionspace"), "sample", "--model", str(tmp_path / "nowhere"), "--out", str(tmp_path / "x")],
                       env=clean_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "checkpoint not found" in r.stdout + r.stderr


def test_the_script_finds_the_cli_without_importing_torch(venv, tmp_path):
    # The `motionspace` script's module finds the package's CLI without running the package's
    # __init__, whose extension loads torch (seconds of start-up for every command).
    code = "import sys, motionspace_cli\nprint(motionspace_cli.cli_path())\nprint('torch' in sys.modules, 'motionspace' in sys.modules)\n"
    r = subprocess.run([str(venv / "bin" / "python"), "-c", code], env=clean_env(), cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-3000:]
    path, imported = r.stdout.split("\n")[:2]
    assert Path(path).resolve().is_relative_to(venv.resolve()), path
    assert imported == "False False", imported


def test_the_installed_cli_views_motions_with_the_packaged_viewer(venv, run_dir, tmp_path):
    # `view` from the installed script, outside the tree: its viewer comes from the package's
    # motionspace/web/, not from the clone the binary was built in.
    r = subprocess.run([str(venv / "bin" / "motionspace"), "sample", "--model", str(run_dir), "--count", "1", "--out", str(tmp_path / "m")],
                       env=clean_env(), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run([str(venv / "bin" / "motionspace"), "view", str(tmp_path / "m"), "--out", str(tmp_path / "site")],
                       env=clean_env(), cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    used = r.stdout.split("viewer files from ")[1].split(")")[0]
    assert Path(used).resolve().is_relative_to(venv.resolve()), f"viewer files from {used}, not from the installed package in {venv}"
    for f in ("index.html", "viewer.js", "vendor/three/build/three.module.js", "manifest.json"):
        assert (tmp_path / "site" / f).is_file(), f


def test_a_fresh_build_is_configured_for_the_installing_interpreters_torch(tmp_path):
    setup = setup_module_functions()
    command = setup.configure_command(tmp_path / "build")
    prefix = next(a for a in command if a.startswith("-DCMAKE_PREFIX_PATH="))
    assert prefix.split("=", 1)[1].split(";")[0] == torch.utils.cmake_prefix_path
    assert f"-DMOTIONSPACE_PYTHON={sys.executable}" in command
    r = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert f"Python module for {sys.executable}" in r.stdout, r.stdout[-3000:]
    cache = (tmp_path / "build" / "CMakeCache.txt").read_text()
    assert "MOTIONSPACE_BUILD_TESTS:BOOL=OFF" in cache
    assert setup.cached_python(tmp_path / "build") == sys.executable


def test_a_build_tree_for_another_torch_is_refused(tmp_path, monkeypatch):
    setup = setup_module_functions()
    (tmp_path / "CMakeCache.txt").write_text(f"MOTIONSPACE_PYTHON:FILEPATH={tmp_path / 'python'}\n")
    fake = tmp_path / "python"
    fake.write_text("#!/bin/sh\necho '0.0.1 /elsewhere/torch'\n")
    fake.chmod(0o755)
    monkeypatch.setenv("MOTIONSPACE_CMAKE_BUILD_DIR", str(tmp_path))
    with pytest.raises(RuntimeError, match="MOTIONSPACE_PYTHON: expected an interpreter with torch"):
        setup.prepare_build_dir()
