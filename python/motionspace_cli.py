"""The `motionspace` script that `pip install` makes, and `python -m motionspace`: the command-line tool.

Runs the CLI executable installed inside the package (`motionspace/bin/motionspace`, put there
by `pip install`); from a build tree (`PYTHONPATH=build/release/python`), the one `MOTIONSPACE_CLI`
names or else the tree's own `build/release/motionspace`. The arguments are the CLI's own
(`motionspace --help`). A module of its own, beside the package rather than in it: importing
anything inside `motionspace` runs its `__init__`, whose extension loads torch (seconds), and the
script needs only the package's folder, which `importlib.util.find_spec` finds without importing.
"""
import importlib.util
import os
import sys
from pathlib import Path


def package_dir() -> Path:
    """The `motionspace` package's folder, found without importing the package."""
    spec = importlib.util.find_spec("motionspace")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("motionspace: the package is not on the path (install it with pip, or set PYTHONPATH)")
    return Path(list(spec.submodule_search_locations)[0]).resolve()


def cli_path() -> str:
    """The CLI executable: the package's own, else $MOTIONSPACE_CLI, else the build tree's; FileNotFoundError otherwise."""
    here = package_dir()
    bundled = here / "bin" / "motionspace"
    named = Path(os.environ["MOTIONSPACE_CLI"]) if os.environ.get("MOTIONSPACE_CLI") else None
    build_tree = here.parents[1] / "motionspace"  # BUILD/python/motionspace/ → BUILD/motionspace
    for candidate in (bundled, named, build_tree):
        if candidate is not None and candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    raise FileNotFoundError(f"motionspace: no CLI executable at {bundled} (install the package with pip, or set MOTIONSPACE_CLI)")


def main() -> None:
    try:
        path = cli_path()
    except FileNotFoundError as e:
        print(e, file=sys.stderr)
        sys.exit(2)
    os.execv(path, [path] + sys.argv[1:])


if __name__ == "__main__":
    main()
