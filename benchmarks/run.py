"""The benchmark harness: ``python benchmarks/run.py [--quick] [--json FILE] [--markdown FILE]``.

The same as ``jaxvis bench`` and ``python -m benchmarks`` (all call ``jaxvis.bench.main``).
"""

from __future__ import annotations

import sys

from jaxvis.bench import main

if __name__ == "__main__":
    sys.exit(main())
