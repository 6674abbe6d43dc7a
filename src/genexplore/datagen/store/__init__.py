"""The snapshot data set on disk: a chunked, compressed Zarr v3 store with checksums on every
map, written by one crash-safe, resumable :class:`StoreWriter` (:mod:`.writer`) and read, every
read checked, through :class:`SnapshotStore` (:mod:`.reader`); :mod:`.schema` holds the format
readers may rely on (names, dtypes, chunking, checksums, split layouts); :mod:`.files` checks
the metadata files and every chunk file before zarr reads them."""

from genexplore.datagen.store.files import METADATA_CHECKSUMS, ChunkFileError, StoreWarning
from genexplore.datagen.store.reader import Damage, SnapshotStore, StoreDamagedError
from genexplore.datagen.store.schema import (
    CHECKSUM_COLUMNS,
    DATASET_FORMAT,
    OLD_FORMATS,
    SMALL_ARRAYS,
    SMALL_CHUNK_MAPS,
    MapBlock,
    SplitLayout,
    checksum,
    record_checksum,
)
from genexplore.datagen.store.writer import FLUSH_MAPS, StoreWriter, lock_file

__all__ = ["CHECKSUM_COLUMNS", "DATASET_FORMAT", "FLUSH_MAPS", "METADATA_CHECKSUMS", "OLD_FORMATS",
           "SMALL_ARRAYS", "SMALL_CHUNK_MAPS", "ChunkFileError", "Damage", "MapBlock", "SnapshotStore", "SplitLayout",
           "StoreDamagedError", "StoreWarning", "StoreWriter", "checksum", "lock_file", "record_checksum"]
