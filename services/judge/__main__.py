"""`python -m tsnav.services.judge`: run the judge service (see `tsnav serve judge --help`)."""

import sys

from tsnav.kernel.serve import main

sys.exit(main("judge"))
