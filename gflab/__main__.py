"""``python -m gflab``: the command line, for environments where the ``gflab`` script is not installed."""

from gflab.cli import main

main()
