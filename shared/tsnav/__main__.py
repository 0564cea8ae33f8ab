"""`python -m tsnav …` is the same as the `tsnav` command."""

from tsnav.cli.main import main

main()
