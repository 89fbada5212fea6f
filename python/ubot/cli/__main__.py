"""``python -m ubot.cli``: the ``ubot`` command."""
import sys

from . import main

sys.exit(main())
