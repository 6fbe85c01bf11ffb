"""``python -m gflab.cli`` (e.g. under ``torchrun``) runs the command line."""

from gflab.cli.app import main

main()
