"""``python -m chainode``: the ``chainode`` command."""

from .cli import run

run()
