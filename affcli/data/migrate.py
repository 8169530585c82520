"""`affcli dataset migrate`: bring a store written by an older affcli to the current manifest schema
(data/schema.py).

In place, the migration is one atomic write: the root zarr.json, with the new manifest, replaces the
old one by a rename (the store's commit protocol, data/store.py), under the store's writer lock so
that no collection appends meanwhile. Until it lands the store is the old version, after it the new
one; no row is rewritten. With `out`, a new store is written instead (data/derive.py), which also
gives every array the self-description attributes (data/manifest.py) that stores written before
them lack; the original is left as it was.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from affcli.data.derive import Part, write_derived
from affcli.data.schema import SCHEMA_VERSION, schema_version, upgrade_manifest
from affcli.data.store import DatasetStore
from affcli.data.subset import open_complete
from affcli.lock import writer_lock


def migrate_store(path: Path, out: Path | None = None, overwrite: bool = False) -> tuple[DatasetStore, int]:
    """Migrate the store at `path` (in place, or to a new store at `out`); returns (the migrated store,
    the version it had). A store already at the current version is left as it is."""
    if out is None:
        with writer_lock(Path(path), "the migration"):
            store = DatasetStore.open(path, writable=True)
            version = schema_version(store.manifest)
            if version < SCHEMA_VERSION:
                store.upgrade()
        return store, version
    store = open_complete(path)
    version = schema_version(store.manifest)
    migrated = write_derived(out, upgrade_manifest(store.manifest), store.specs, [Part(store, np.arange(store.committed))],
                             "migrate", {"from_version": version}, overwrite=overwrite)
    return migrated, version
