"""Store formats of dogm-flow, one frozen subpackage per schema version. Stdlib and numpy only.

Versioning: ``data_schemas.v1`` declares schema version "1" (``SCHEMA_VERSION``); a change to
any array, dimension or attribute makes a new subpackage (``v2/``) and leaves v1 untouched, so
old stores keep validating. ``LATEST`` names the version that writers use.
"""

from data_schemas import v1

LATEST = v1
SCHEMA_VERSIONS: dict[str, object] = {v1.SCHEMA_VERSION: v1}

__all__ = ["LATEST", "SCHEMA_VERSIONS", "v1"]
