"""The version of a store's manifest content (``schema_version``) and what each version means.

``format_version`` (owned by data/store.py) is the container: a Zarr v3 group with the manifest in
its root attributes and one row per rollout in every array; it has been 1 since the first store.
``schema_version`` is what the manifest *says*, in the way run_record.py versions a checkpoint's
record apart from its container:

    1  (no key) every store written before the key existed. Readers supply the defaults these
       stores rely on: ``tuple_by`` ["object", "outcome"], ``action_channel`` "measured" (joints/
       held the measured angles before the key), no ``derivation``.
    2  the key itself; ``tuple_by`` and ``action_channel`` are always stated; a store made from
       other stores (merge, filter, split, migrate --out: data/derive.py) records them in
       ``derivation``.

A store without the key is version 1 rather than an error: that is exactly what every store
written before this module looks like, and they must keep opening. A newer version is refused,
because this affcli cannot know what its keys mean (a row it would misread is worse than no row).
``upgrade_manifest`` brings a version-1 manifest to the current one (``affcli dataset migrate``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from affcli.errors import StoreError

SCHEMA_KEY = "schema_version"
SCHEMA_VERSION = 2
# What a version-1 store means when it leaves these keys out (the readers' defaults).
V1_DEFAULTS: dict[str, Any] = {"tuple_by": ["object", "outcome"], "action_channel": "measured"}


def schema_version(manifest: dict[str, Any]) -> int:
    """The manifest's schema version; 1 when it has none (written before the key existed)."""
    return manifest.get(SCHEMA_KEY, 1)


def check_schema_version(path: Path, manifest: dict[str, Any]) -> None:
    """StoreError, one line, for a malformed or newer schema version; older ones are read as they are."""
    from affcli import __version__

    version = schema_version(manifest)
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise StoreError(f"{path}: manifest schema_version {version!r} is not a positive integer")
    if version > SCHEMA_VERSION:
        raise StoreError(
            f"{path} was written by a newer affcli (manifest schema_version {version}; this affcli "
            f"{__version__} reads versions 1..{SCHEMA_VERSION}); upgrade affcli to read it"
        )


def upgrade_manifest(manifest: dict[str, Any]) -> dict[str, Any]:
    """A copy of a manifest of any readable version, stated as the current one: the version-1
    defaults written out (a key already present is kept) and the current version stamped."""
    out = dict(manifest)
    for key, value in V1_DEFAULTS.items():
        out.setdefault(key, list(value) if isinstance(value, list) else value)
    out[SCHEMA_KEY] = SCHEMA_VERSION
    return out
