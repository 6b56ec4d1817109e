"""Warnings that point at the user's line, whatever the depth of the call."""

import os
import sys

__all__ = ["user_stacklevel"]

_PACKAGE = os.path.dirname(os.path.abspath(__file__))
#: scikit-learn's wrappers of ``fit`` (``_fit_context``) sit between the user and us.
_WRAPPERS = (os.path.join("sklearn", "base.py"),)


def user_stacklevel():
    """The ``stacklevel`` for ``warnings.warn`` that names the user's frame.

    Counts the frames from the caller of this function up to the first one
    outside the package (and outside scikit-learn's ``fit`` wrapper), so the
    warning points at the line that called the estimator.

    Examples
    --------
    >>> from sklearn_piesn._warn import user_stacklevel
    >>> user_stacklevel() >= 1
    True
    """
    frame = sys._getframe(1)
    level = 1
    while frame is not None:
        path = os.path.abspath(frame.f_code.co_filename)
        if not (path.startswith(_PACKAGE + os.sep) or path.endswith(_WRAPPERS)):
            return level
        frame = frame.f_back
        level += 1
    return level
