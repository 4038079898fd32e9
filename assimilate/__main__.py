"""``python -m assimilate``: the command line (see ``assimilate.cli``)."""
import sys

from .cli import main

sys.exit(main())
