"""The extractor benchmark, as ``python benchmarks/extraction.py [--set real] [...]``.

The code is `sar_pz.bench.extraction` (also ``sar-pz bench extraction``); this script keeps the
command that the project's reports quote."""

import sys

from sar_pz.bench.extraction import main

if __name__ == "__main__":
    sys.exit(main())
