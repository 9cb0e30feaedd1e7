"""``python -m service.cli``: the same command line as ``knitshell``."""

from service.cli import main

main()
