"""Where results live: the campaign folder's manifest, lock, atomic files, checksums and CSV writing."""

from . import interrupts
from ._lock import held_locks, release_held
from .folder import MANIFEST, MANIFEST_CHECKSUM, REPORT, STORE_FORMAT, TEXT_COLUMNS, Store, StoreError, order_columns

__all__ = ["MANIFEST", "MANIFEST_CHECKSUM", "REPORT", "STORE_FORMAT", "TEXT_COLUMNS", "Store", "StoreError", "held_locks",
           "interrupts", "order_columns", "release_held"]
