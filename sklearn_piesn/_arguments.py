"""Constructor arguments stored unchanged: the scikit-learn convention, written once.

scikit-learn's ``get_params``, ``set_params``, ``clone`` and ``repr`` read
an object's configuration from the attributes named by the arguments of its
``__init__``; each argument is stored under its own name, unchanged, with no
validation or derived value (that happens where the object is used).
"""

__all__ = ["store_arguments"]


def store_arguments(obj, arguments):
    """Set every argument of the calling constructor as an attribute of ``obj``.

    The names come from the constructor's own ``locals()``, so a parameter
    cannot be left unstored or stored under another name; a subclass whose
    ``__init__`` has other arguments and calls ``super().__init__()`` stores
    the parent's arguments there and its own itself.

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
    for name, value in arguments.items():
        # ``__class__`` is in locals() of any method that calls super()
        if name not in ("self", "__class__"):
            setattr(obj, name, value)
