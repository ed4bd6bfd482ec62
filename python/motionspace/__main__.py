"""`python -m motionspace …` (and the `motionspace` script pip installs): the command-line tool.

Runs the CLI executable installed inside the package (`motionspace/bin/motionspace`, put there
by `pip install`); from a build tree (`PYTHONPATH=build/release/python`), the one `MOTIONSPACE_CLI`
names or else the tree's own `build/release/motionspace`. The arguments are the CLI's own
(`python -m motionspace --help`).
"""
import os
import sys
from pathlib import Path


def cli_path() -> str:
    """The CLI executable: the package's own, else $MOTIONSPACE_CLI; FileNotFoundError otherwise."""
    here = Path(__file__).resolve().parent
    bundled = here / "bin" / "motionspace"
    named = Path(os.environ.get("MOTIONSPACE_CLI", "")) if os.environ.get("MOTIONSPACE_CLI") else None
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
