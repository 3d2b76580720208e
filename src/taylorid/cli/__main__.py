"""``python -m taylorid.cli``."""

from . import main

main()
