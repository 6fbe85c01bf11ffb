"""``python -m gflab``: the command line, for environments where the ``gflab`` script is not installed."""

from gflab.cli import main

if __name__ == "__main__":  # not when a spawned worker process imports the parent's main module
    main()
