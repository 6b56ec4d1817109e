"""Validate the numpydoc docstring of every public object of sklearn_piesn.

Usage::

    python tools/check_docstrings.py            # exit status 1 if any error
    python tools/check_docstrings.py --by-file  # the errors grouped by source file

The public objects are the modules of the public API, everything in their
``__all__``, and the public methods and properties that classes define in
sklearn_piesn (methods inherited from scikit-learn or numpy are theirs).
Each is checked with :func:`numpydoc.validate.validate`; all of numpydoc's
checks apply except :data:`IGNORED`, each ignored for the reason given there.
"""

import argparse
import importlib
import inspect
import os
import sys
from collections import defaultdict

from numpydoc.docscrape import get_doc_object
from numpydoc.validate import Validator, validate

#: The modules whose ``__all__`` is the public API.
PUBLIC_MODULES = (
    "sklearn_piesn",
    "sklearn_piesn.systems",
    "sklearn_piesn.datasets",
    "sklearn_piesn.model_selection",
    "sklearn_piesn.plotting",
    "sklearn_piesn.exceptions",
    "sklearn_piesn.control",
    "sklearn_piesn.__main__",
)

#: numpydoc checks that do not fit this package, and why.
IGNORED = {
    # PEP 257 puts the summary on the line of the opening quotes, as every
    # docstring here does; numpydoc's GL01 wants it on the next line.
    "GL01": "summary on the opening line (PEP 257)",
    # A one-line summary that says everything needs no extended summary.
    "ES01": "no extended summary needed",
    # See Also is optional in numpydoc's own guide; where a link helps it is given.
    "SA01": "See Also optional",
    # numpydoc's format lets a single return value be named ("Y : ndarray"); the
    # package names it throughout so that the text and the equations can refer to it.
    "RT02": "a single return value may be named",
}


class _NoSourceLine(Validator):
    """numpydoc's validator for a module without ``def`` or ``class``.

    numpydoc looks for the definition line (for ``# numpydoc ignore``
    comments) and fails on such a module (``__init__.py``); there is none.
    """

    def __init__(self, obj_name):
        super().__init__(get_doc_object(Validator._load_obj(obj_name)))

    @property
    def source_file_def_line(self):
        return None


def public_objects():
    """``(import path, object)`` of every public object, each once."""
    seen, out = set(), []

    def add(path, obj):
        if id(obj) not in seen:
            seen.add(id(obj))
            out.append((path, obj))

    for mod_name in PUBLIC_MODULES:
        mod = importlib.import_module(mod_name)
        add(mod_name, mod)
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if inspect.ismodule(obj) or not (inspect.isclass(obj) or callable(obj)):
                continue  # constants (SCHEMES) and the version string have no docstring form
            path = f"{mod_name}.{name}"
            add(path, obj)
            if inspect.isclass(obj):
                for attr, member in _own_members(obj):
                    add(f"{path}.{attr}", member)
    return out


def _own_members(cls):
    """Public methods and properties that sklearn_piesn defines for ``cls``."""
    for klass in cls.__mro__:
        if not (klass.__module__ or "").startswith("sklearn_piesn"):
            continue
        for attr, member in vars(klass).items():
            if attr.startswith("_"):
                continue
            if isinstance(member, (staticmethod, classmethod)):
                member = member.__func__
            if inspect.isfunction(member) or isinstance(member, property):
                yield attr, member


def source_file(obj):
    """The file that defines ``obj``, relative to the repository."""
    target = obj.fget if isinstance(obj, property) else obj
    try:
        path = inspect.getsourcefile(inspect.unwrap(target))
    except TypeError:
        return "?"
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    return os.path.relpath(path, root) if path else "?"


def errors():
    """``[(file, import path, code, message)]`` of every error not in :data:`IGNORED`."""
    out = []
    for path, obj in public_objects():
        try:
            result = validate(path)
        except StopIteration:
            result = validate(path, validator_cls=_NoSourceLine)
        for code, message in result["errors"]:
            if code not in IGNORED:
                out.append((source_file(obj), path, code, message))
    return out


def main(argv=None):
    """Print the errors; return 1 if there are any, else 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--by-file", action="store_true", help="group the errors by file")
    args = parser.parse_args(argv)
    found = errors()
    n_objects = len(public_objects())
    if args.by_file:
        groups = defaultdict(list)
        for file, path, code, message in found:
            groups[file].append((path, code, message))
        for file in sorted(groups):
            print(f"{file}: {len(groups[file])} error(s)")
            for path, code, message in groups[file]:
                print(f"  {path}: {code} {message}")
    else:
        for file, path, code, message in found:
            print(f"{file}: {path}: {code} {message}")
    ignored = ", ".join(f"{c} ({why})" for c, why in IGNORED.items())
    print(f"{len(found)} error(s) in {n_objects} public objects; ignored checks: {ignored}",
          file=sys.stderr)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
