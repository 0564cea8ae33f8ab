"""`python -m tsnav.services.perception`: run the perception service (see `tsnav serve perception --help`)."""

import sys

from tsnav.kernel.serve import main

sys.exit(main("perception"))
