"""Build of the Python package for `pip install --no-build-isolation .` (PEP 517 via setuptools).

The extension `motionspace._motionspace` and the CLI executable are CMake targets of this
repository (`motionspace_python`, `motionspace`). This file configures CMake for the installing
interpreter — its `torch.utils.cmake_prefix_path` first on CMAKE_PREFIX_PATH, MOTIONSPACE_PYTHON
set to it — builds the two targets, and puts the module, the CLI (as `motionspace/bin/`) and the web viewer
with the three.js files it imports (`motionspace/web/`, where the CLI's `view` finds them) into
the wheel. Environment:

  MOTIONSPACE_CMAKE_BUILD_DIR  reuse this configured build tree (e.g. build/release) instead of a
                               fresh one; it must have been configured for an interpreter that
                               imports the same torch (checked)
  MOTIONSPACE_PIP_NO_BUILD=1   with it: package the module and CLI the tree already holds, build
                               nothing (the tests, which run beside other users of that tree)
  CMAKE_BUILD_PARALLEL_LEVEL   build jobs (CMake's own variable)
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent


def torch_identity(python: str) -> str:
    """The torch `python` imports: its version and the real path of its package folder."""
    code = "import os, torch; print(torch.__version__, os.path.realpath(os.path.dirname(torch.__file__)))"
    return subprocess.run([python, "-c", code], check=True, capture_output=True, text=True).stdout.strip()


def cmake_prefix_path() -> str:
    """torch's CMake prefix for this interpreter, before anything else CMake searches."""
    import torch.utils

    prefixes = [torch.utils.cmake_prefix_path]
    if os.environ.get("CMAKE_PREFIX_PATH"):
        prefixes.append(os.environ["CMAKE_PREFIX_PATH"])
    return ";".join(prefixes)


def check_abi() -> None:
    """The Debian libraries the project links (fmt, libzip, spdlog, …) use the C++11 string ABI; a
    torch built with the old one cannot share std::string with them."""
    import torch

    if not torch.compiled_with_cxx11_abi():
        raise RuntimeError(f"torch {torch.__version__} ({torch.__file__}): compiled_with_cxx11_abi(): expected True, got False "
                           "(motionspace links libraries built with the C++11 ABI; install a torch built with it)")


def fresh_build_dir() -> Path:
    return ROOT / "build" / f"pip-cp{sys.version_info[0]}{sys.version_info[1]}"


def configure_command(build_dir: Path) -> list:
    """The CMake configure line of a fresh build for this interpreter (library, module and CLI only).

    No path of a particular distribution: LibTorch is found from `torch.utils.cmake_prefix_path`
    (a pip PyTorch ships its CMake package there; Debian's python3-torch does not, and CMake's
    default search then finds libtorch-dev's, the same binaries)."""
    command = ["cmake", "-S", str(ROOT), "-B", str(build_dir), "-DCMAKE_BUILD_TYPE=Release",
               f"-DCMAKE_PREFIX_PATH={cmake_prefix_path()}", f"-DMOTIONSPACE_PYTHON={sys.executable}",
               "-DMOTIONSPACE_BUILD_TESTS=OFF", "-DMOTIONSPACE_BUILD_BENCH=OFF"]
    if shutil.which("ninja"):
        command += ["-G", "Ninja"]
    return command


def cached_python(build_dir: Path) -> str:
    """MOTIONSPACE_PYTHON of a configured build tree."""
    for line in (build_dir / "CMakeCache.txt").read_text().splitlines():
        if line.startswith("MOTIONSPACE_PYTHON:"):
            return line.split("=", 1)[1]
    raise RuntimeError(f"{build_dir}/CMakeCache.txt: MOTIONSPACE_PYTHON: missing (not a motionspace build tree)")


def prepare_build_dir() -> Path:
    """A build tree configured for this interpreter's torch: the one named by the environment (checked), else a fresh one."""
    named = os.environ.get("MOTIONSPACE_CMAKE_BUILD_DIR", "")
    if named:
        build_dir = Path(named).resolve()
        if not (build_dir / "CMakeCache.txt").is_file():
            raise RuntimeError(f"MOTIONSPACE_CMAKE_BUILD_DIR={named}: CMakeCache.txt: missing (configure it first, e.g. scripts/build.sh)")
        configured, ours = torch_identity(cached_python(build_dir)), torch_identity(sys.executable)
        if configured != ours:
            raise RuntimeError(f"MOTIONSPACE_CMAKE_BUILD_DIR={named}: MOTIONSPACE_PYTHON: expected an interpreter with torch {ours}, got {configured}")
        return build_dir
    check_abi()
    build_dir = fresh_build_dir()
    # CMake keeps a found LibTorch in its cache: a tree configured for another torch starts afresh.
    identity_file = build_dir / "motionspace-torch.txt"
    ours = torch_identity(sys.executable)
    if identity_file.is_file() and identity_file.read_text() != ours:
        (build_dir / "CMakeCache.txt").unlink(missing_ok=True)
    subprocess.run(configure_command(build_dir), check=True)
    identity_file.write_text(ours)
    return build_dir


def copy_web_viewer(package: Path) -> bool:
    """web/viewer and the three.js files of web/viewer/vendor.txt into package/web (the layout the
    CLI's `view` looks for beside its executable's folder). False, copying nothing, when three.js is
    not installed in web/node_modules (`npm ci` in web/): `view` then needs MOTIONSPACE_WEB_DIR."""
    web = ROOT / "web"
    vendor = [line for line in (web / "viewer" / "vendor.txt").read_text().splitlines() if line and not line.startswith("#")]
    three = web / "node_modules" / "three"
    if not all((three / f).is_file() for f in vendor):
        print(f"setup.py: three.js is not installed in {three}: the package's `motionspace view` will need MOTIONSPACE_WEB_DIR", file=sys.stderr)
        return False
    target = package / "web"
    shutil.rmtree(target, ignore_errors=True)
    shutil.copytree(web / "viewer", target / "viewer")
    for f in vendor:
        (target / "node_modules" / "three" / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(three / f, target / "node_modules" / "three" / f)
    return True


def module_file(build_dir: Path) -> Path:
    found = sorted((build_dir / "python" / "motionspace").glob("_motionspace*.so"))
    if len(found) != 1:
        raise RuntimeError(f"{build_dir}/python/motionspace: expected one _motionspace*.so, got {[p.name for p in found]}")
    return found[0]


if __name__ == "__main__":
    from setuptools import Extension, setup
    from setuptools.command.build_ext import build_ext

    class CMakeExtension(Extension):
        """An extension that CMake builds (no sources for setuptools to compile)."""

        def __init__(self, name: str):
            super().__init__(name, sources=[])

    class CMakeBuild(build_ext):
        def build_extension(self, ext):
            build_dir = prepare_build_dir()
            if not (os.environ.get("MOTIONSPACE_PIP_NO_BUILD") and os.environ.get("MOTIONSPACE_CMAKE_BUILD_DIR")):
                subprocess.run(["cmake", "--build", str(build_dir), "--target", "motionspace_python", "motionspace"], check=True)
            target = Path(self.get_ext_fullpath(ext.name))
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(module_file(build_dir), target)
            cli = target.parent / "bin" / "motionspace"
            cli.parent.mkdir(exist_ok=True)
            shutil.copy2(build_dir / "motionspace", cli)
            copy_web_viewer(target.parent)

    setup(ext_modules=[CMakeExtension("motionspace._motionspace")], cmdclass={"build_ext": CMakeBuild})
