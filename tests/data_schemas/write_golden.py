"""Write the golden file of the current schema: ``make golden`` (never run by a test).

A change to the golden file is a change to the store format: review its diff, and bump the
schema version (a new ``data_schemas/v2/``) when existing stores would no longer read.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from data_schemas import LATEST

GOLDEN_DIR = Path(__file__).parent / "golden"


def main() -> None:
    path = GOLDEN_DIR / f"v{LATEST.SCHEMA_VERSION}.json"
    path.write_text(json.dumps(LATEST.schema_as_dict(), indent=2) + "\n")
    sys.stdout.write(f"wrote {path}\n")


if __name__ == "__main__":
    main()
