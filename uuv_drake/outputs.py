"""The output folder of a run: checked before anything runs, written atomically, never
anything of the user's deleted.

A run writes into a hidden staging folder beside ``--out`` and renames it into place
at the end. The finished folder holds a marker file, ``.uuv-drake``, with the command
that wrote it and the list of files it wrote. A later run may replace an existing
``--out`` only when that marker is there and the folder holds nothing the marker does
not list (a file the user added is refused, not deleted); an empty folder is used as
it is; any other existing path is refused before anything is simulated.

A staging folder holds ``.uuv-drake-staging`` with its process id, so a run killed by
SIGKILL (SIGTERM and Ctrl-C clean up at once) leaves a folder that the next run in the
same place removes once that process is gone.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import tempfile
from pathlib import Path

from uuv_drake.errors import OutputFolderError

MARKER = ".uuv-drake"
"""Marker file of a folder that uuv-drake wrote (JSON: command, files)."""
STAGING_MARKER = ".uuv-drake-staging"
"""Marker file of a staging folder (its process id)."""
STAGING_PREFIX = ".uuv_drake_run_"

__all__ = ["MARKER", "check_out_folder", "staged_out_folder"]


def _foreign_entries(out: Path) -> list[str]:
    """Paths under ``out`` (relative) that its marker does not list; [MARKER] if unmarked."""
    marker = out / MARKER
    if not marker.is_file():
        return [MARKER]
    try:
        listed = set(json.loads(marker.read_text())["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return [MARKER]
    foreign = []
    for path in sorted(out.rglob("*")):
        relative = path.relative_to(out).as_posix()
        if path.is_dir() and not path.is_symlink():
            continue
        if relative != MARKER and relative not in listed:
            foreign.append(relative)
    return foreign


def check_out_folder(out: Path) -> None:
    """Raise OutputFolderError unless a run may write ``out``: a new path in a writable
    folder, an empty folder, or a folder an earlier run wrote and nobody added to."""
    out = Path(out)
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise OutputFolderError(f"--out {out} is an existing file; name a folder")
    if out.is_dir():
        if not any(out.iterdir()):
            parent_ok = os.access(out, os.W_OK | os.X_OK)
            if not parent_ok:
                raise OutputFolderError(f"--out {out} is not writable")
            return
        foreign = _foreign_entries(out)
        if foreign == [MARKER]:
            raise OutputFolderError(
                f"--out {out} exists and was not written by uuv-drake (no {MARKER} in it); "
                "name a new or empty folder, or remove it yourself")
        if foreign:
            raise OutputFolderError(
                f"--out {out} holds '{foreign[0]}' that uuv-drake did not write"
                + (f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else "")
                + "; move it away or name another folder")
        if not os.access(out.parent if str(out.parent) else Path("."), os.W_OK | os.X_OK):
            raise OutputFolderError(f"--out {out}: its folder {out.parent} is not writable")
        return
    ancestor = out.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputFolderError(f"--out {out} lies below {ancestor}, which is a file")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputFolderError(f"--out {out}: {ancestor} is not writable")


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_staging(parent: Path) -> None:
    """Staging folders in ``parent`` whose run is gone (killed with SIGKILL)."""
    for folder in parent.glob(STAGING_PREFIX + "*"):
        marker = folder / STAGING_MARKER
        try:
            pid = int(marker.read_text())
        except (OSError, ValueError):
            continue
        if not _process_alive(pid):
            shutil.rmtree(folder, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM raises KeyboardInterrupt inside the block, so ``finally`` clauses run."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def staged_out_folder(out: Path, command: str = ""):
    """Yield a staging folder for a run's outputs; on success it replaces ``out``.

    Checks ``out`` first (OutputFolderError), and on any exception, Ctrl-C or SIGTERM
    removes the staging folder and leaves ``out`` as it was."""
    check_out_folder(Path(out))
    out = Path(out).absolute()
    parent = out.parent
    parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_staging(parent)
    with _terminate_as_interrupt():
        staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=parent))
        try:
            (staging / STAGING_MARKER).write_text(str(os.getpid()))
            yield staging
            (staging / STAGING_MARKER).unlink()
            files = sorted(p.relative_to(staging).as_posix() for p in staging.rglob("*")
                           if not p.is_dir())
            (staging / MARKER).write_text(json.dumps({"command": command, "files": files},
                                                     indent=1) + "\n")
            mode = 0o777 & ~_umask()
            for folder in [staging, *(p for p in staging.rglob("*") if p.is_dir())]:
                folder.chmod(mode)
            _replace(out, staging)
        finally:
            shutil.rmtree(staging, ignore_errors=True)


def _replace(out: Path, staging: Path) -> None:
    """Rename ``staging`` to ``out``; an existing ``out`` (checked again: marked and
    holding only its own files, or empty) is moved aside first and then removed."""
    if out.exists():
        check_out_folder(out)
        old = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out.parent))
        old.rmdir()
        out.rename(old)
        try:
            staging.rename(out)
        except OSError:
            old.rename(out)
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        staging.rename(out)
