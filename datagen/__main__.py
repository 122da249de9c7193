"""``python -m datagen`` = ``lwplan-datagen``."""

from __future__ import annotations

import sys

from .cli import main

sys.exit(main())
