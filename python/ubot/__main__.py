"""``python -m ubot``: the ``ubot`` command."""
import sys

from .cli import main

sys.exit(main())
