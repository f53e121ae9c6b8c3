"""Writing files without losing what was there.

Every file fsto writes goes to a temporary file in the same folder, is flushed to disk, and then
takes the target's name in one step: a kill, a full disk or a failing writer leaves the earlier file
whole, never a half-written one. With ``overwrite=False`` an existing file is never replaced, even
by a writer racing this one: the new file is linked to the name, which fails if the name exists.
A new file gets the permissions an ordinary write would give it (0o666 less the umask), and a
replaced file keeps its own.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from fsto.errors import OutputError

EXISTS = "exists; choose another name or remove it (overwrite=True, or --force on the command line, replaces it)"


def check_target(path: str | os.PathLike[str], *, overwrite: bool, inputs: Iterable[str | os.PathLike[str]] = ()) -> Path:
    """Raises :class:`OutputError` now, before any work, if ``path`` cannot take a new file: it
    is one of ``inputs`` (never replaced), a folder, exists while ``overwrite`` is off, or its folder
    is missing or not writable. Returns the path."""
    target = Path(path)
    for given in inputs:
        if _same_file(target, Path(given)):
            raise OutputError(target, "is an input of this command; choose another output")
    if target.is_dir():
        raise OutputError(target, "is a folder; give a file name")
    if target.exists() and not overwrite:
        raise OutputError(target, EXISTS)
    folder = target.parent
    if not folder.is_dir():
        raise OutputError(target, f"its folder {os.fspath(folder)!r} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(target, f"its folder {os.fspath(folder)!r} is not writable")
    return target


def write_text(path: str | os.PathLike[str], text: str, *, overwrite: bool = True) -> None:
    """Writes ``text`` (UTF-8) to ``path`` atomically; :class:`OutputError` says why it could not."""
    write_bytes(path, text.encode("utf-8"), overwrite=overwrite)


def write_bytes(path: str | os.PathLike[str], data: bytes, *, overwrite: bool = True) -> None:
    """Writes ``data`` to ``path`` atomically; :class:`OutputError` says why it could not."""

    def write(temporary: Path) -> None:
        with open(temporary, "wb") as file:
            file.write(data)

    write_with(path, write, overwrite=overwrite)


def write_with(path: str | os.PathLike[str], writer: Callable[[Path], None], *, overwrite: bool = True) -> None:
    """Calls ``writer`` with a temporary path in ``path``'s folder (same suffix, so writers that
    choose the format by the name still can), then moves the file it wrote to ``path``."""
    target = Path(path)
    with _temporary(target) as temporary:
        try:
            writer(temporary)
            _sync(temporary)
            if overwrite:
                os.replace(temporary, target)
            else:
                _link_new(temporary, target)
        except OutputError:
            raise
        except OSError as err:
            raise OutputError(target, _reason(err)) from None
    with contextlib.suppress(OSError):
        _sync_folder(target.parent)


def makedirs(folder: str | os.PathLike[str]) -> Path:
    """Creates ``folder`` and its parents if missing; :class:`OutputError` if it cannot."""
    path = Path(folder)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(path, "exists and is not a folder") from None
    except OSError as err:
        raise OutputError(path, _reason(err)) from None
    return path


@contextlib.contextmanager
def _temporary(target: Path) -> Iterator[Path]:
    try:
        handle, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}.", suffix=target.suffix)
    except OSError as err:
        raise OutputError(target, _reason(err)) from None
    temporary = Path(name)
    try:
        os.fchmod(handle, _mode_of(target))
    finally:
        os.close(handle)
    try:
        yield temporary
    finally:
        with contextlib.suppress(FileNotFoundError):
            temporary.unlink()


def _mode_of(target: Path) -> int:
    """The permissions the file written to ``target`` takes: the replaced file's, or a new file's."""
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except OSError:
        return 0o666 & ~_umask()


def _umask() -> int:
    # Linux tells the umask without changing it; elsewhere it is set and restored.
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _link_new(temporary: Path, target: Path) -> None:
    try:
        os.link(temporary, target)
    except FileExistsError:
        raise OutputError(target, EXISTS) from None
    except OSError as err:
        if err.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        # A file system without hard links: check, then replace (a race with another writer remains).
        if target.exists():
            raise OutputError(target, EXISTS) from None
        os.replace(temporary, target)


def _sync(path: Path) -> None:
    with open(path, "rb") as file:
        os.fsync(file.fileno())


def _sync_folder(folder: Path) -> None:
    handle = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(handle)
    finally:
        os.close(handle)


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _reason(err: OSError) -> str:
    return err.strerror or str(err)
