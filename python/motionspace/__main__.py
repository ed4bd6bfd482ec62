"""`python -m motionspace …` (and the `motionspace` script pip installs): the command-line tool.

Runs the CLI executable installed inside the package (`motionspace/bin/motionspace`, put there
by `pip install`); from a build tree, the one `MOTIONSPACE_CLI` names. The arguments are the
CLI's own (`python -m motionspace --help`).
"""
import os
import sys
from pathlib import Path


def cli_path() -> str:
    """The CLI executable: the package's own, else $MOTIONSPACE_CLI; FileNotFoundError otherwise."""
    bundled = Path(__file__).resolve().parent / "bin" / "motionspace"
    if bundled.is_file() and os.access(bundled, os.X_OK):
        return str(bundled)
    named = os.environ.get("MOTIONSPACE_CLI", "")
    if named and os.access(named, os.X_OK):
        return named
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
