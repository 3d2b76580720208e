"""Files: safe reads and writes, data readers by suffix, and the model-file format.

Readers are registered by file suffix (`register_reader`); model kinds by the
``"kind"`` of the file (`register_model_kind`), so `load_model` knows no estimator
by name. Nothing read is ever executed.
"""

from ._modelfile import (
    FORMAT_NAME,
    FORMAT_VERSION,
    Fields,
    ModelFileMixin,
    read_document,
    write_document,
)
from ._persistence import load_model, model_kinds, register_model_kind, save_model
from ._readers import (
    Table,
    list_readers,
    parquet_chunks,
    read_table,
    register_reader,
    unregister_reader,
)
from ._safe import OutputError, atomic_write_bytes, atomic_write_text, check_readable

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "Fields",
    "ModelFileMixin",
    "OutputError",
    "Table",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_readable",
    "list_readers",
    "load_model",
    "model_kinds",
    "parquet_chunks",
    "read_document",
    "read_table",
    "register_model_kind",
    "register_reader",
    "save_model",
    "unregister_reader",
    "write_document",
]
