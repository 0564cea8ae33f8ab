"""`python -m tsnav.services.llm`: run the local model server (see `tsnav serve llm --help`)."""

import sys

from tsnav.kernel.serve import main

sys.exit(main("llm"))
