"""``python -m benchmarks [--quick] [--json FILE] [--markdown FILE]``: ``jaxvis bench``."""

from __future__ import annotations

import sys

from jaxvis.bench import main

sys.exit(main())
