"""``python -m flatbundle.core`` is the ``flatbundle`` command."""

import sys

from .cli import main

sys.exit(main())
