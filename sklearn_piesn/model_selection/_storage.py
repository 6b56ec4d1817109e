"""Where an Optuna study lives: memory, a file, or a database server."""

import os

__all__ = ["open_storage", "import_optuna"]

_SQLITE_SUFFIXES = (".db", ".sqlite", ".sqlite3")
_JOURNAL_SUFFIXES = (".log", ".journal", ".jsonl")


def import_optuna():
    """Optuna, or an ImportError that says how to install it."""
    try:
        import optuna
    except ImportError as exc:  # pragma: no cover - exercised without optuna only
        raise ImportError(
            "This needs Optuna: pip install 'sklearn-piesn[optuna]' (or pip install "
            "optuna optuna-integration pandas)."
        ) from exc
    return optuna


def _hide_password(text, url):
    """``text`` with the password of ``url`` (if any) replaced by ``***``."""
    try:
        from sqlalchemy.engine import make_url

        password = make_url(url).password
    except Exception:
        password = None
    if password:
        from urllib.parse import quote

        for form in {str(password), quote(str(password), safe="")}:
            text = text.replace(form, "***")
    return text


def _missing(module):
    import importlib.util

    return importlib.util.find_spec(module) is None


def _database(url):
    """An Optuna RDBStorage on ``url``, or a ValueError without the password."""
    optuna = import_optuna()
    engine_kwargs = None
    if url.startswith("sqlite"):
        # Several local workers may write at once: wait for the lock, do not fail.
        engine_kwargs = {"connect_args": {"timeout": 60}}
    try:
        return optuna.storages.RDBStorage(url, engine_kwargs=engine_kwargs)
    except Exception as exc:
        hint = ""
        if url.startswith("postgresql://") and _missing("psycopg") and not _missing("psycopg2"):
            hint = (
                " SQLAlchemy 2.1 reads postgresql:// as the psycopg (3) driver, which is "
                "not installed; name the installed psycopg2 driver: "
                "postgresql+psycopg2://user:password@host:port/db."
            )
        elif url.startswith("postgresql"):
            hint = (
                " A PostgreSQL storage needs a driver (pip install psycopg2-binary, or "
                "sklearn-piesn[engines], and a URL postgresql+psycopg2://...), a "
                "reachable server, the right user and password, and an existing "
                "database (createdb)."
            )
        # The driver's message may quote the URL: chain nothing, hide the password.
        message = _hide_password(
            f"storage={url!r} cannot be opened ({type(exc).__name__}: {exc}).{hint}", url
        )
        raise ValueError(message) from None


def open_storage(storage):
    """Turn the ``storage`` argument of ``optuna_search`` into an Optuna storage.

    Parameters
    ----------
    storage : None, str, path-like or optuna.storages.BaseStorage
        None stays None (Optuna keeps the study in memory).  A path ending in
        ``.db``, ``.sqlite`` or ``.sqlite3`` is an SQLite file; one ending in
        ``.log``, ``.journal`` or ``.jsonl`` an Optuna journal file
        (``JournalStorage`` on a ``JournalFileBackend``); a string with
        ``://`` a database URL (``postgresql+psycopg2://user:password@host:port/db``,
        ``mysql+pymysql://...``, ``sqlite:///...``).  A storage object is
        returned as it is.

    Returns
    -------
    storage : optuna.storages.BaseStorage or None
        What Optuna's functions (``create_study``, ``load_study``) take as
        ``storage``; None where ``storage`` is None.

    Raises
    ------
    ValueError
        Naming ``storage`` (its password hidden) and what to change: an
        unknown suffix, a missing folder, or a database that cannot be
        reached.

    Examples
    --------
    A study in a journal file, reopened by Optuna's own ``load_study``
    (which takes only URLs or storage objects, not file names):

    >>> import os, tempfile
    >>> import optuna
    >>> from sklearn_piesn.model_selection import open_storage
    >>> path = os.path.join(tempfile.mkdtemp(), "search.log")
    >>> _ = optuna.create_study(study_name="four-tank", storage=open_storage(path))
    >>> optuna.load_study(study_name="four-tank", storage=open_storage(path)).study_name
    'four-tank'

    A database that cannot be reached is named, its password hidden:

    >>> try:
    ...     open_storage("postgresql+psycopg2://me:secret@127.0.0.1:1/db")
    ... except ValueError as exc:
    ...     print(str(exc).split(" (")[0], "secret" in str(exc))
    storage='postgresql+psycopg2://me:***@127.0.0.1:1/db' cannot be opened False
    """
    optuna = import_optuna()
    if storage is None or isinstance(storage, optuna.storages.BaseStorage):
        return storage
    if not isinstance(storage, (str, os.PathLike)):
        raise ValueError(
            f"storage must be None, a file path, a database URL or an Optuna storage, "
            f"got {storage!r}."
        )
    text = os.fspath(storage)
    if "://" in text:
        return _database(text)
    low = text.lower()
    if not low.endswith(_SQLITE_SUFFIXES + _JOURNAL_SUFFIXES):
        raise ValueError(
            f"storage={text!r}: cannot tell which storage this is. Give a path ending "
            f"in {'/'.join(_SQLITE_SUFFIXES)} (SQLite), in "
            f"{'/'.join(_JOURNAL_SUFFIXES)} (journal file), or a database URL such as "
            "'postgresql+psycopg2://user:password@host:5432/db'."
        )
    path = os.path.abspath(os.path.expanduser(text))
    parent = os.path.dirname(path)
    if not os.path.isdir(parent):
        raise ValueError(
            f"storage={text!r} cannot be opened: the folder {parent!r} does not exist. "
            "Create it first or choose another path."
        )
    if low.endswith(_SQLITE_SUFFIXES):
        return _database("sqlite:///" + path)
    from optuna.storages.journal import JournalFileBackend

    try:
        return optuna.storages.JournalStorage(JournalFileBackend(path))
    except Exception as exc:
        raise ValueError(
            f"storage={text!r} cannot be opened as an Optuna journal file "
            f"({type(exc).__name__}: {exc})."
        ) from exc
