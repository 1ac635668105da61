"""Where results live: the campaign folder's manifest, lock, atomic files, checksums and CSV writing."""

from .folder import MANIFEST, REPORT, STORE_FORMAT, TEXT_COLUMNS, Store, StoreError, order_columns

__all__ = ["MANIFEST", "REPORT", "STORE_FORMAT", "TEXT_COLUMNS", "Store", "StoreError", "order_columns"]
