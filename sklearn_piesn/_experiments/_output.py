"""Where ``reproduce`` writes: checked before computing, replaced atomically.

A result folder is complete or absent, never partial or mixed:

- :func:`check_output` runs before any experiment and refuses, with a
  one-line :class:`OutputError`, a target that is a file, lies below
  something that is not a folder, cannot be written (``/proc``, a read-only
  folder), or holds files that are not results of this command (they are
  never deleted);
- :func:`replace_folder` writes a run into a fresh hidden folder next to the
  target (``.NAME.partial-*``) and renames it into place; a previous result
  folder is first renamed aside (``.NAME.old-*``) and removed only after
  the new one is in place.  SIGINT is held back during the two renames, so
  an interrupt leaves either the old complete set or the new one.  A process
  killed outright (SIGKILL) can leave the two hidden folders behind, the old
  set complete in ``.NAME.old-*``.
"""

import contextlib
import json
import os
import shutil
import signal
import tempfile
import threading
import time
from dataclasses import dataclass

#: The file whose presence (with an ``experiment`` key) marks a result folder.
MARKER = "results.json"


class OutputError(ValueError):
    """An ``--output`` folder that cannot take the results (one-line message)."""


@dataclass(frozen=True)
class Target:
    """A checked output folder.

    Attributes
    ----------
    path : str
        Absolute path of the folder.
    previous : str or None
        What a previous run left there (``"four-tank, written 2025-01-01
        12:00"``), None for a new or empty folder.
    """

    path: str
    previous: object = None


def previous_result(path):
    """A description of the result folder at ``path``, or None if it is not one."""
    try:
        with open(os.path.join(path, MARKER)) as fh:
            name = json.load(fh).get("experiment")
    except (OSError, ValueError, AttributeError):
        return None
    if not isinstance(name, str):
        return None
    when = time.strftime("%Y-%m-%d %H:%M", time.localtime(os.path.getmtime(
        os.path.join(path, MARKER))))
    return f"{name}, written {when}"


def _visible(path):
    return [e for e in os.listdir(path) if not e.startswith(".")]


def _writable_ancestor(path):
    """The nearest existing ancestor of ``path``; it must be a folder we can write in."""
    parent = os.path.dirname(path)
    while not os.path.lexists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise OutputError(f"--output {path}: {parent} is a file, not a folder.")
    try:  # a real write, not os.access: root passes access checks that /proc still refuses
        os.rmdir(tempfile.mkdtemp(prefix=".sklearn-piesn-probe-", dir=parent))
    except OSError as exc:
        raise OutputError(
            f"--output {path}: cannot write in {parent} ({exc.strerror or exc}); "
            "choose another folder.") from None
    return parent


def check_output(path, experiments=None):
    """Check an ``--output`` folder before anything is computed.

    Parameters
    ----------
    path : str
        The folder of one experiment's results or, with ``experiments``, the
        folder of ``reproduce all`` (one subfolder per experiment and a
        ``summary.csv``).
    experiments : sequence of str, optional
        The subfolders ``reproduce all`` writes.

    Returns
    -------
    Target
        For ``reproduce all``, ``previous`` lists the experiment folders
        that will be replaced.

    Raises
    ------
    OutputError
        With a one-line message naming ``--output`` and what to change.

    Examples
    --------
    >>> import tempfile, os
    >>> from sklearn_piesn._experiments._output import check_output
    >>> check_output(os.path.join(tempfile.mkdtemp(), "new")).previous is None
    True
    """
    path = os.path.abspath(os.path.expanduser(path))
    if os.path.lexists(path) and not os.path.isdir(path):
        raise OutputError(f"--output {path} is a file, not a folder: name a new or empty "
                          "folder.")
    # a single folder is renamed into place in its parent; "all" writes inside its folder
    _writable_ancestor(path if experiments is None else os.path.join(path, experiments[0]))
    if not os.path.isdir(path):
        return Target(path)
    try:
        entries = _visible(path)
    except OSError as exc:
        raise OutputError(f"--output {path}: cannot list it ({exc.strerror or exc}).") from None
    if not entries:
        return Target(path)
    if experiments is None:
        previous = previous_result(path)
        if previous is None:
            raise OutputError(
                f"--output {path} holds files that are not results of this command: name a "
                "new or empty folder (nothing was deleted).")
        return Target(path, previous)
    allowed = set(experiments) | {"summary.csv"}
    foreign = [e for e in entries if e not in allowed
               or (e != "summary.csv" and previous_result(os.path.join(path, e)) is None)]
    if foreign:
        raise OutputError(
            f"--output {path} holds files that are not results of this command "
            f"({', '.join(sorted(foreign)[:3])}{', ...' if len(foreign) > 3 else ''}): name a "
            "new or empty folder (nothing was deleted).")
    return Target(path, ", ".join(sorted(e for e in entries if e != "summary.csv")) or None)


@contextlib.contextmanager
def _sigint_held():
    """Hold SIGINT back until the block is done, then raise KeyboardInterrupt."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def replace_folder(target, write):
    """Write a result folder in one piece, replacing a previous one atomically.

    Parameters
    ----------
    target : str
        The folder to create or replace (checked by :func:`check_output`).
    write : callable
        ``write(folder)`` writes the files into ``folder``, a fresh hidden
        folder next to ``target``; if it raises (or is interrupted), that
        folder is removed and ``target`` is untouched.

    Returns
    -------
    str or None
        What was replaced (:func:`previous_result`), None if nothing was.

    Examples
    --------
    >>> import os, tempfile
    >>> from sklearn_piesn._experiments._output import replace_folder
    >>> target = os.path.join(tempfile.mkdtemp(), "res")
    >>> def write(folder):
    ...     open(os.path.join(folder, "a.txt"), "w").close()
    >>> replace_folder(target, write) is None, os.listdir(target)
    (True, ['a.txt'])
    """
    target = os.path.abspath(target)
    parent, base = os.path.split(target)
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=f".{base}.partial-", dir=parent)
    old = None
    try:
        write(tmp)
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp's 0700 is for the partial folder only
        previous = previous_result(target) if os.path.isdir(target) else None
        with _sigint_held():
            if os.path.isdir(target):
                old = tempfile.mkdtemp(prefix=f".{base}.old-", dir=parent)
                os.rename(target, old)  # onto the empty placeholder: atomic
            os.rename(tmp, target)
    except BaseException:
        if old is not None and not os.path.exists(target):
            os.rename(old, target)  # the new set never arrived: put the old one back
            old = None
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # gone already after a successful rename
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    return previous


def replace_file(path, write):
    """Write one file atomically: ``write(tmp_path)``, then rename it onto ``path``.

    Parameters
    ----------
    path : str
    write : callable
        ``write(tmp_path)`` writes the file.

    Returns
    -------
    bool
        Whether a previous file was replaced.
    """
    parent, base = os.path.split(os.path.abspath(path))
    os.makedirs(parent, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{base}.partial-", dir=parent)
    os.close(fd)
    existed = os.path.exists(path)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise
    return existed
