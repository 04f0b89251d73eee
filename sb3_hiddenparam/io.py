"""Safe archives: safetensors arrays plus JSON metadata, written atomically, never unpickled."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from safetensors import SafetensorError, safe_open
from safetensors.numpy import load_file, save

__all__ = [
    "ARCHIVE_VERSION",
    "archive_kind",
    "arrays_digest",
    "atomic_write_bytes",
    "atomic_write_text",
    "load_archive",
    "save_archive",
    "save_figure",
]

ARCHIVE_VERSION = 1


def _umask() -> int:
    """The process umask (read once; ``os.umask`` can only be read by setting it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def arrays_digest(arrays: Mapping[str, np.ndarray], prefix: str = "") -> str:
    """
    SHA-256 over ``prefix`` and the names, dtypes, shapes and bytes of ``arrays``.

    :param arrays: name -> array (hashed in name order)
    :param prefix: text hashed first
    :return: the hex digest
    """
    sha = hashlib.sha256(prefix.encode())
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        sha.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
        sha.update(array.tobytes())
    return sha.hexdigest()


def _digest(arrays: Mapping[str, np.ndarray], kind: str, metadata_json: str) -> str:
    """An archive's checksum: over the kind, the metadata and the arrays."""
    return arrays_digest(arrays, f"{kind}|{metadata_json}|")


def _write_atomically(path: str | os.PathLike[str], write: Callable[[str], None]) -> Path:
    """
    Let ``write(tmp)`` fill a temporary file in the destination folder, flush it to disk, then
    rename it to ``path``: readers see the old file or the whole new one, never a part; on any
    error (an interrupt included) the temporary file is removed and ``path`` is untouched.

    :param path: destination file
    :param write: writes the complete file at the path it is given
    :return: the destination path
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"cannot write {path}: it is a folder; pass a file path")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as file:
            os.fsync(file.fileno())
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """
    Write ``data`` to ``path`` atomically (temporary file in the same folder, then rename).

    :param path: destination file
    :param data: the bytes to write
    :return: the destination path
    """

    def write(tmp: str) -> None:
        Path(tmp).write_bytes(data)

    return _write_atomically(path, write)


def save_figure(figure: Any, path: str | os.PathLike[str], *, dpi: int = 120) -> Path:
    """
    Save a matplotlib figure atomically, in the format its suffix names (e.g. ``.png``).

    :param figure: the figure (anything with matplotlib's ``savefig``)
    :param path: destination file
    :param dpi: resolution
    :return: the path
    :raises ValueError: if ``path`` has no file format suffix
    """
    import io

    suffix = os.fspath(path).rsplit(".", 1)[-1] if "." in os.path.basename(path) else ""
    if not suffix:
        raise ValueError(f"path must end in a file format suffix such as .png, got {path!r}")
    buffer = io.BytesIO()
    figure.savefig(buffer, format=suffix, dpi=dpi)
    return atomic_write_bytes(path, buffer.getvalue())


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def save_archive(
    path: str | os.PathLike[str], kind: str, arrays: dict[str, np.ndarray], metadata: dict[str, Any]
) -> Path:
    """
    Save arrays and JSON metadata as one safetensors file, atomically.

    :param path: destination file (``.safetensors`` is the usual suffix)
    :param kind: what the archive holds, checked again on load (e.g. ``"TrajectoryDataset"``)
    :param arrays: name -> NumPy array
    :param metadata: JSON-serialisable metadata
    :return: the destination path
    """
    arrays = {name: np.ascontiguousarray(value) for name, value in arrays.items()}
    try:
        metadata_json = json.dumps(metadata, allow_nan=False)  # key order kept (e.g. columns)
    except (TypeError, ValueError) as error:
        raise type(error)(
            f"cannot save {path}: its metadata must be JSON-serialisable with finite numbers "
            f"({error})"
        ) from error
    header = {
        "kind": kind,
        "archive_version": str(ARCHIVE_VERSION),
        "sha256": _digest(arrays, kind, metadata_json),
        "metadata": metadata_json,
    }
    # serialised here and written by our atomic writer: safetensors' save_file writes through
    # a temporary file of its own (.tmpXXXXXX), which a kill mid-write left behind
    return atomic_write_bytes(path, save(arrays, metadata=header))


def load_archive(
    path: str | os.PathLike[str], kind: str | tuple[str, ...]
) -> tuple[dict[str, np.ndarray], dict]:
    """
    Load an archive written by :func:`save_archive`, checking its kind, version and checksum.

    No code from the file is executed: arrays are raw tensors, metadata is JSON.

    :param path: the archive
    :param kind: the kind the caller expects, or the kinds it reads (one format under several
        names)
    :return: ``(arrays, metadata)``
    :raises FileNotFoundError: if ``path`` does not exist
    :raises ValueError: if the file is truncated, tampered with, or of another kind
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No such archive: {path}")
    try:
        arrays = load_file(path)
        with safe_open(path, framework="numpy") as file:
            header = file.metadata() or {}
    except (SafetensorError, OSError, ValueError) as error:
        raise ValueError(
            f"{path} is not a readable sb3_hiddenparam archive (truncated or corrupted?): {error}"
        ) from error
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    if header.get("kind") not in kinds:
        expected = " or ".join(map(repr, kinds))
        raise ValueError(f"{path} holds a {header.get('kind')!r} archive, expected {expected}")
    version = header.get("archive_version")
    if version != str(ARCHIVE_VERSION):
        raise ValueError(
            f"{path} has archive_version {version!r}; this release reads version {ARCHIVE_VERSION}"
        )
    metadata_json = header.get("metadata", "")
    if header.get("sha256") != _digest(arrays, header["kind"], metadata_json):
        raise ValueError(f"{path} failed its checksum: the file was modified after it was saved")
    try:
        metadata = json.loads(metadata_json)
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} has unreadable metadata: {error}") from error
    return arrays, metadata


def archive_kind(path: str | os.PathLike[str]) -> str | None:
    """
    The kind an archive's header names, read without checking the archive (``None`` if the
    file is missing or not a safetensors file): to pick the class that loads it, before
    :func:`load_archive` checks it.

    :param path: the archive
    :return: its ``kind``, or ``None``
    """
    try:
        with safe_open(Path(path), framework="numpy") as file:
            return (file.metadata() or {}).get("kind")
    except (SafetensorError, OSError, ValueError):
        return None
