"""``python -m peachcal.cli``: the command line, as the ``peachcal`` entry point runs it."""

from peachcal.cli import main

main()
