"""Persistence: atomic file writes, plain JSON values, and the checkpoint file format.

Everything the package writes to disk goes through here: the CLI's outputs
(``result.json``, CSV tables, figures), the result store's JSON columns and
run keys, and checkpoints of a running simulation.

* :func:`atomic_write` writes through a temporary sibling and ``os.replace``,
  so a reader (or a crash) never sees half a file. A path that is a symbolic
  link is written through: :func:`write_target` resolves it, and the target is
  replaced (beside it, in its own folder), while the link stays a link.
* :func:`json_value` turns numpy scalars, arrays and tuples into plain JSON
  values, with non-finite floats as ``null`` (strict JSON has no NaN);
  :func:`canonical_json` is the one canonical text of a value (sorted keys,
  no spaces), from which run keys and scene words are hashed.
* A checkpoint is an ``.npz`` archive of plain numeric arrays plus one JSON
  document (``meta``). It is read with ``allow_pickle=False`` always: a file
  that is not one of ours gets a one-line :class:`CheckpointError` and is
  never unpickled. The document carries the format version and a sha256
  checksum of itself and of every array (``sha256``), and the archive's comment
  the sha256 of the file's bytes before it, all verified before anything in
  the file is used; what the fields must hold is
  :mod:`shearzone_graph.state_schema`'s.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import secrets
import stat
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

import numpy as np

__all__ = ["atomic_write", "atomic_writer", "write_target", "json_value", "canonical_json",
           "CheckpointError", "write_checkpoint", "read_checkpoint", "document_text",
           "array_digest", "CHECKPOINT_FORMAT", "CHECKPOINT_VERSION"]

CHECKPOINT_FORMAT = "shearzone-graph checkpoint"
#: 2: the ``sha256`` record of the document and of every array. Version 1 files (without it)
#: are refused: nothing would tell a damaged one from a sound one.
CHECKPOINT_VERSION = 2
#: The algorithm of the checksums, and the name of their record in the document.
CHECKSUM = "sha256"
# A checkpoint holds a handful of arrays (xi and two per accumulated field).
_MAX_MEMBERS = 64
# A checkpoint's JSON document is a few kilobytes per thousand bands; anything
# far larger is not one of ours.
_MAX_META_CHARS = 200_000_000


def write_target(path: str | os.PathLike) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or the final target of the
    symbolic link(s) it is.

    A link is written through, never replaced by a regular file: the new content goes to
    a temporary file beside the target and is renamed onto the target, so the link stays
    a link and every other name of the target sees the new content.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    Path
        ``path`` when it is not a symbolic link, else the link's target (absolute; a link
        whose target does not exist yet gives the path where the target is made).

    Examples
    --------
    >>> import tempfile, os
    >>> d = tempfile.mkdtemp(); os.symlink("real.json", os.path.join(d, "link.json"))
    >>> write_target(os.path.join(d, "link.json")).name
    'real.json'
    """
    path = Path(path)
    return Path(os.path.realpath(path)) if path.is_symlink() else path


@contextmanager
def atomic_writer(path: str | os.PathLike, mode: str = "wb") -> Iterator[IO]:
    """A file handle on a temporary sibling of ``path``, renamed onto ``path`` on success.

    Parameters
    ----------
    path : str or path-like
        The file to (re)write; its folder must exist. A symbolic link is written
        through (:func:`write_target`): its target is replaced, the link stays a link.
    mode : {"wb", "w"}

    Yields
    ------
    file object

    Notes
    -----
    The temporary file is flushed and fsync'ed before ``os.replace``, so after
    a crash the path holds either the old or the new content, never a mix. It
    has a short name of its own (``.tmp-`` and random letters, created
    exclusively, so no other file is ever written over), whatever the length of
    ``path``'s name. If the block raises, the temporary file is removed and
    ``path`` is untouched. A file that is replaced keeps its permission bits.
    """
    path = write_target(path)
    try:
        mode_bits = stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        mode_bits = None
    while True:
        tmp = path.with_name(f".tmp-{secrets.token_hex(6)}")
        try:   # 0o666 less the umask, as open() would give the file
            fd = os.open(tmp, (os.O_RDWR if "+" in mode else os.O_WRONLY)
                         | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:   # pragma: no cover - 48 random bits
            continue
    try:
        with open(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        if mode_bits is not None:
            os.chmod(tmp, mode_bits)
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            tmp.unlink()


def atomic_write(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_writer`).

    Parameters
    ----------
    path : str or path-like
        The file to (re)write; its folder must exist.
    data : bytes or str
        The whole content (text is written in the platform's default encoding).

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "x.txt")
    >>> atomic_write(p, "done\\n"); open(p).read()
    'done\\n'
    """
    with atomic_writer(path, "wb" if isinstance(data, bytes) else "w") as fh:
        fh.write(data)


def json_value(v):
    """``v`` as plain JSON values; non-finite floats become ``None``.

    Parameters
    ----------
    v : object
        Nested dicts, lists, tuples, numpy arrays and scalars, and plain values.

    Returns
    -------
    object
        The same structure with dict keys as strings, arrays and tuples as
        lists, numpy scalars as Python scalars and NaN/inf as ``None``.

    Examples
    --------
    >>> json_value({"a": np.float64("nan"), "b": (np.int64(2), np.array([0.5]))})
    {'a': None, 'b': [2, [0.5]]}
    """
    if isinstance(v, dict):
        return {str(k): json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_value(x) for x in v]
    if isinstance(v, np.ndarray):
        return json_value(v.tolist())
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


def canonical_json(obj) -> str:
    """The canonical JSON text of ``obj``: sorted keys, no spaces, no NaN.

    Parameters
    ----------
    obj : object
        Plain JSON values (see :func:`json_value`).

    Returns
    -------
    str

    Raises
    ------
    ValueError
        ``obj`` holds a non-finite float.

    Examples
    --------
    >>> canonical_json({"b": 1, "a": [1.5, None]})
    '{"a":[1.5,null],"b":1}'
    """
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


# --- checkpoints ------------------------------------------------------------------------
class CheckpointError(ValueError):
    """A checkpoint file cannot be used; the one-line message says why."""


def array_digest(name: str, arr: np.ndarray) -> str:
    """The sha256 of one checkpoint array: its name, dtype, shape and bytes (C order)."""
    arr = np.asarray(arr)
    h = hashlib.sha256(f"{name}\0{arr.dtype.str}\0{arr.shape}\0".encode())
    h.update(np.ascontiguousarray(arr).reshape(-1).view(np.uint8))
    return h.hexdigest()


def _text_digest(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()


def document_text(doc: dict, arrays: dict) -> str:
    """The JSON text of a checkpoint's document, its checksum record last.

    The record (``sha256``) holds the sha256 of the text of the document without it, and of
    every array (:func:`array_digest`); ``doc``'s own record, if any, is replaced. The text
    is made once and hashed as it is, so a large document costs one more hash, not another
    JSON pass.

    Parameters
    ----------
    doc : dict
        JSON-ready values.
    arrays : dict of str to ndarray

    Returns
    -------
    str
    """
    body = json.dumps({k: v for k, v in doc.items() if k != CHECKSUM})
    rec = {"meta": _text_digest(body), **{k: array_digest(k, a) for k, a in arrays.items()}}
    return body[:-1] + (", " if body != "{}" else "") + f'"{CHECKSUM}": {json.dumps(rec)}}}'


def _body_digest(text: str, rec) -> str | None:
    """The digest of the text of the document without its record (the inverse of
    :func:`document_text`), or None if the text does not end with the record."""
    tail = f'"{CHECKSUM}": {json.dumps(rec)}}}'
    if not text.endswith(tail):
        return None
    head = text[:-len(tail)]
    body = "{}" if head == "{" else head[:-2] + "}" if head.endswith(", ") else None
    return None if body is None else _text_digest(body)


def write_checkpoint(path: str | os.PathLike, meta: dict, arrays: dict) -> None:
    """Write a checkpoint atomically: ``meta`` as JSON beside plain numeric ``arrays``.

    Parameters
    ----------
    path : str or path-like
        A symbolic link is written through (:func:`atomic_writer`).
    meta : dict
        JSON-ready state; the format name, its version and the checksum record
        (``sha256``: of the document and of every array) are added, and the archive
        is sealed: its comment is the sha256 of every byte before it.
    arrays : dict of str to ndarray
        Numeric arrays (no object arrays: they would need pickle to read).
    """
    if "meta" in arrays:
        raise ValueError("a checkpoint array may not be named 'meta'")
    doc = dict(meta, format=CHECKPOINT_FORMAT, format_version=CHECKPOINT_VERSION)
    text = document_text(doc, arrays)
    with atomic_writer(path, "w+b") as fh:
        np.savez(fh, meta=np.array(text), **arrays)
        _seal(fh)


# The archive's comment: this prefix and the sha256 (hex) of every byte before it, so that a
# change anywhere in the file (a zip header, a timestamp) is seen, not only in its content.
_SEAL = b"shearzone-graph sha256 "
_SEAL_LEN = len(_SEAL) + 64


def _sealed_digest(fh, body: int) -> str:
    h = hashlib.sha256()
    fh.seek(0)
    while body > 0:
        chunk = fh.read(min(body, 1 << 20))
        if not chunk:
            break
        h.update(chunk)
        body -= len(chunk)
    return h.hexdigest()


def _seal(fh) -> None:
    """Give the zip archive just written to ``fh`` (no comment yet) its seal as its comment."""
    fh.seek(-22, os.SEEK_END)
    end = fh.read(22)
    if end[:4] != b"PK\x05\x06" or end[-2:] != b"\0\0":  # pragma: no cover - zipfile's own
        raise RuntimeError("the checkpoint archive does not end with an empty comment")
    fh.seek(-2, os.SEEK_END)
    fh.write(_SEAL_LEN.to_bytes(2, "little") + _SEAL)
    fh.flush()
    size = fh.tell()
    digest = _sealed_digest(fh, size)
    fh.seek(size)
    fh.write(digest.encode())


def _check_seal(path, where: str) -> None:
    """The file's bytes match the seal its archive comment holds (see :func:`_seal`)."""
    with open(path, "rb") as fh:
        size = fh.seek(0, os.SEEK_END)
        fh.seek(max(size - _SEAL_LEN, 0))
        tail = fh.read()
        if size < _SEAL_LEN + 22 or not tail.startswith(_SEAL):
            raise CheckpointError(f"{where} is damaged: its archive has no seal (the sha256 "
                                  "of its bytes)")
        if _sealed_digest(fh, size - 64) != tail[len(_SEAL):].decode("ascii", "replace"):
            raise CheckpointError(f"{where} is damaged: its bytes do not match the sha256 "
                                  "seal of its archive")


def _check_members(path, where: str) -> None:
    """Refuse an archive whose members are not plain ``.npy`` arrays of the size they claim,
    before any of them is loaded (a damaged header must not ask for terabytes)."""
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
        if len(infos) > _MAX_MEMBERS:
            raise CheckpointError(f"{where} was not written by shearzone-graph "
                                  f"({len(infos)} members)")
        for info in infos:
            if not info.filename.endswith(".npy"):
                raise CheckpointError(f"{where} was not written by shearzone-graph "
                                      f"(member {info.filename!r})")
            with zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                read_header = {(1, 0): np.lib.format.read_array_header_1_0,
                               (2, 0): np.lib.format.read_array_header_2_0}.get(version)
                if read_header is None:
                    raise CheckpointError(f"{where} is damaged or truncated")
                shape, _, dtype = read_header(fh)
                header = fh.tell()
            if dtype.hasobject:
                raise CheckpointError(f"{where} was not written by shearzone-graph (holds "
                                      "object data, which is never loaded)")
            size = math.prod(shape) * dtype.itemsize
            if header + size != info.file_size:
                raise CheckpointError(f"{where} is damaged: array "
                                      f"{info.filename[:-4]!r} does not hold what its header "
                                      "says")


def read_checkpoint(path: str | os.PathLike) -> tuple[dict, dict]:
    """Read a checkpoint written by :func:`write_checkpoint`, never unpickling anything.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    meta : dict
        The JSON document (its ``sha256`` record verified).
    arrays : dict of str to ndarray
        Every other member of the archive, each matching its checksum.

    Raises
    ------
    CheckpointError
        The file cannot be read, is not an ``.npz`` archive, is damaged (a
        checksum does not match), was not written by shearzone-graph, or is of
        another format version (an older one, without checksums, is refused too).
        The file is only read.
    """
    where = f"checkpoint {str(path)!r}"
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
        if not zipfile.is_zipfile(path):
            if head == b"PK\x03\x04":  # a zip archive's start without its end
                raise CheckpointError(f"{where} is damaged or truncated")
            raise CheckpointError(f"{where} is not a shearzone-graph checkpoint "
                                  "(not an .npz archive)")
    except OSError as exc:
        raise CheckpointError(f"{where} cannot be read: {exc.strerror or exc}") from None
    try:
        _check_members(path, where)
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z.files:
                raise CheckpointError(f"{where} was not written by shearzone-graph "
                                      "(no meta record)")
            raw = z["meta"]
            if raw.dtype.kind != "U" or raw.shape != () or raw.dtype.itemsize > 4 * _MAX_META_CHARS:
                raise CheckpointError(f"{where} was not written by shearzone-graph "
                                      "(meta record is not text)")
            text = str(raw)
            meta = json.loads(text)
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except CheckpointError:
        raise
    except (json.JSONDecodeError, UnicodeError):
        raise CheckpointError(f"{where} was not written by shearzone-graph "
                              "(meta record is not JSON)") from None
    except ValueError as exc:
        # numpy refuses object arrays with a hint at allow_pickle: not ours, and never loaded
        if "pickle" in str(exc):
            raise CheckpointError(f"{where} was not written by shearzone-graph (holds "
                                  "object data, which is never loaded)") from None
        raise CheckpointError(f"{where} is damaged or truncated") from None
    except Exception:   # noqa: BLE001 - whatever a damaged archive makes zipfile or numpy
        # raise (BadZipFile, EOFError, a CRC error, a header that ast.literal_eval cannot
        # parse: SyntaxError, tokenize.TokenError ...) is a damaged file
        raise CheckpointError(f"{where} is damaged or truncated") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{where} was not written by shearzone-graph")
    _check_version(meta, where)
    _verify(meta, text, arrays, where)
    try:
        _check_seal(path, where)
    except OSError as exc:
        raise CheckpointError(f"{where} cannot be read: {exc.strerror or exc}") from None
    return meta, arrays


def _check_version(meta: dict, where: str) -> None:
    if "format_version" not in meta:
        raise CheckpointError(f"{where} has no format_version: it is from before format "
                              "versions, or damaged, and is not resumed; move it away to start "
                              "the run again")
    fv = meta["format_version"]
    if isinstance(fv, bool) or not isinstance(fv, int):
        raise CheckpointError(f"{where} is damaged: format_version is {fv!r}, not a version "
                              "number")
    if fv > CHECKPOINT_VERSION:
        raise CheckpointError(f"{where} has format_version {fv}, newer than this version "
                              f"understands ({CHECKPOINT_VERSION})")
    if fv < CHECKPOINT_VERSION:
        raise CheckpointError(f"{where} has format_version {fv}, from before checkpoints "
                              f"carried checksums (format_version {CHECKPOINT_VERSION}): it "
                              "cannot be verified and is not resumed; move it away to start "
                              "the run again")


def _verify(meta: dict, text: str, arrays: dict, where: str) -> None:
    """Every checksum of the record matches, and the record covers every array."""
    rec = meta.get(CHECKSUM)
    if not isinstance(rec, dict) or not all(isinstance(v, str) for v in rec.values()):
        raise CheckpointError(f"{where} is damaged: its {CHECKSUM} record is missing or not "
                              "a record of checksums")
    for name in sorted(set(rec) - {"meta"} - set(arrays)):
        raise CheckpointError(f"{where} is damaged: array {name!r} is missing")
    for name in sorted(set(arrays) - set(rec)):
        raise CheckpointError(f"{where} is damaged: array {name!r} has no checksum")
    if rec.get("meta") != _body_digest(text, rec):
        raise CheckpointError(f"{where} is damaged: its meta record does not match its "
                              f"{CHECKSUM} checksum")
    for name in sorted(arrays):
        if rec[name] != array_digest(name, arrays[name]):
            raise CheckpointError(f"{where} is damaged: array {name!r} does not match its "
                                  f"{CHECKSUM} checksum")
