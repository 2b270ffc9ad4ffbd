"""``python -m formationlab``: the command-line interface."""

from formationlab.cli import entry

entry()
