"""Constructor arguments stored unchanged: the scikit-learn convention, written once.

scikit-learn's ``get_params``, ``set_params``, ``clone`` and ``repr`` read
an object's configuration from the attributes named by the arguments of its
``__init__``; each argument is stored under its own name, unchanged, with no
validation or derived value (that happens where the object is used).
"""

import inspect

__all__ = ["store_arguments"]


def store_arguments(obj, arguments):
    """Set every argument of ``type(obj).__init__`` as an attribute of ``obj``.

    The names come from the constructor's signature, so a parameter cannot
    be left unstored or stored under another name.

    Parameters
    ----------
    obj : object
        The object under construction (``self``).
    arguments : dict
        The constructor's ``locals()`` before anything else is assigned: every
        argument by name.

    Examples
    --------
    >>> from sklearn_piesn._arguments import store_arguments
    >>> class Tank:
    ...     def __init__(self, area=28.0, outlet=0.071):
    ...         store_arguments(self, locals())
    >>> vars(Tank(outlet=0.057))
    {'area': 28.0, 'outlet': 0.057}
    """
    names = list(inspect.signature(type(obj).__init__).parameters)[1:]  # all but self
    for name in names:
        setattr(obj, name, arguments[name])
