"""`python -m motionspace …`: the command-line tool, as the `motionspace` script runs it
(`motionspace_cli`, beside this package)."""
from motionspace_cli import main

if __name__ == "__main__":
    main()
