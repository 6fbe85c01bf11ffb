"""``python -m gflab.cli`` (e.g. under ``torchrun``) runs the command line."""

from gflab.cli.app import main

if __name__ == "__main__":  # not when a spawned worker process imports the parent's main module
    main()
