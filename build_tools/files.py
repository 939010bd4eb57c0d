"""Atomic output files, CSV time series and deterministic zips: a temporary file in the target folder, then a rename."""
from __future__ import annotations

import contextlib
import csv
import io
import os
import tempfile
import zipfile
from collections.abc import Container, Iterator, Mapping, Sequence
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds.

    On any exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


#: the timestamp of every zip entry (the paper's publication date): the same inputs give the same bytes
ZIP_DATE = (2024, 2, 21, 0, 0, 0)


def write_zip(path: str | os.PathLike, entries: Mapping[str, bytes], *, stored: Container[str] = (),
              executable_prefix: str | None = None) -> Path:
    """Write a deterministic zip atomically: sorted names, fixed timestamps, fixed permissions.

    Parameters
    ----------
    entries : mapping
        Name in the zip -> bytes; deflated unless the name is in ``stored``.
    executable_prefix : str, optional
        Entries under it get mode 755 (an FMU's ``binaries/``), the others 644.
    """
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w") as z:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_STORED if name in stored else zipfile.ZIP_DEFLATED
            executable = executable_prefix is not None and name.startswith(executable_prefix)
            info.external_attr = (0o755 if executable else 0o644) << 16
            z.writestr(info, entries[name])
    return Path(path)


def write_csv(path: str | os.PathLike, series: Mapping[str, Sequence[float]]) -> Path:
    """Write equally long series as CSV, ``time`` first, with full float precision."""
    names = list(series)
    if "time" in names:
        names.remove("time")
        names.insert(0, "time")
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    writer.writerows(zip(*(series[n] for n in names)))
    return write_text(path, buf.getvalue())
