"""``python -m opt2vla.cli``."""

from opt2vla.cli import main

main()
