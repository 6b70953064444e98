"""``python -m surfaceflow`` is the ``surfaceflow`` command."""
import sys

from surfaceflow.cli import main

sys.exit(main())
