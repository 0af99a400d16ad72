"""The archive's file: every write is whole MCAP records, and the file is cut back to the last
whole write if one fails, so a full disk (or a size limit) never leaves a torn record behind.

The archive's writer (bench.record.mcap_writer.Writer) writes through this object (write / tell /
flush). Each of its writes is a run of complete records, so `committed` (the file size after the last successful write) is always
a record boundary. On a failed write the file is truncated to `committed`, a small ballast file
kept beside the archive is deleted to make room, and the archive is closed with DataEnd + Footer
(no summary: readers then scan it linearly, `bench record recover` adds the index).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from bench.record.mcap_writer import MAGIC, data_end, footer

BALLAST_BYTES = 64 * 1024   # room for the closing records after the disk filled up


class ArchiveWriteError(OSError):
    """Writing the archive failed (disk full, file size limit, I/O error); the file on disk holds
    whole records up to the last successful write."""


def _reserve(path: Path) -> None:
    """The ballast: BALLAST_BYTES of the disk taken (allocated, not written where the file
    system can: no data for the archive's fsync to flush with it)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        try:
            os.posix_fallocate(fd, 0, BALLAST_BYTES)
        except OSError as exc:
            if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                raise
            os.write(fd, b"\0" * BALLAST_BYTES)    # (a file system without fallocate)
    finally:
        os.close(fd)


def ballast_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.reserve")


class Sink:
    def __init__(self, path: Path):
        self.path = Path(path)
        try:
            self.fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError as exc:
            err = ArchiveWriteError(f"cannot create {self.path}: {exc.strerror or exc}")
            err.errno = exc.errno
            raise err from None
        self.committed = 0
        self.failed: OSError | None = None
        self.bytes_written = 0
        self._ballast = ballast_path(self.path)
        try:
            _reserve(self._ballast)
        except OSError:
            self._ballast.unlink(missing_ok=True)   # no room even for that: the first write will say so

    # -- the interface the writer uses ------------------------------------------------------------
    def write(self, data) -> int:
        if self.failed is not None:
            raise self.failed
        view = memoryview(data)
        done = 0
        try:
            while done < len(view):
                n = os.write(self.fd, view[done:])
                if n <= 0:
                    raise OSError(28, "No space left on device")
                done += n
        except OSError as exc:
            self._fail(exc)
            raise self.failed from None
        self.committed += done
        self.bytes_written += done
        return done

    def tell(self) -> int:
        return self.committed

    def flush(self) -> None:
        if self.failed is not None:
            raise self.failed

    # -- ending ---------------------------------------------------------------------------------------
    def _fail(self, exc: OSError) -> None:
        what = exc.strerror or str(exc)
        self.failed = ArchiveWriteError(f"cannot write {self.path}: {what}; the archive keeps "
                                        f"everything up to the last chunk written")
        self.failed.errno = exc.errno
        try:
            os.ftruncate(self.fd, self.committed)
            os.lseek(self.fd, self.committed, os.SEEK_SET)
            self.drop_ballast()
            os.write(self.fd, data_end() + footer() + MAGIC)
        except OSError:
            try:
                os.ftruncate(self.fd, self.committed)   # still no room: readable by recover
            except OSError:
                pass

    def drop_ballast(self) -> None:
        try:
            self._ballast.unlink()
        except OSError:
            pass

    def close(self, fsync: bool = True) -> None:
        if self.fd < 0:
            return
        try:
            if fsync and self.failed is None:
                os.fsync(self.fd)
        finally:
            os.close(self.fd)
            self.fd = -1
            self.drop_ballast()
