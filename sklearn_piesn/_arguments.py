"""Constructor arguments stored unchanged: the scikit-learn convention, written once.

scikit-learn's ``get_params``, ``set_params``, ``clone`` and ``repr`` read
an object's configuration from the attributes named by the arguments of its
``__init__``; each argument is stored under its own name, unchanged, with no
validation or derived value (that happens where the object is used).
"""

__all__ = ["extend_parameters", "store_arguments"]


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


def extend_parameters(parent, **extra):
    """Class decorator: an ``__init__`` taking ``parent``'s parameters and ``extra``.

    The parameter list of a family of estimators is then written once: a
    subclass names only the parameters it adds, keyword-only, with their
    defaults, in order.  The constructor stores every argument unchanged
    (:func:`store_arguments`), and its explicit signature is what
    ``inspect.signature``, scikit-learn's ``get_params``/``clone``/``repr``,
    ``help`` and the documentation read.

    Parameters
    ----------
    parent : type
        The class whose ``__init__`` parameters come first, in its order
        and with its defaults.
    **extra
        The parameters added, each with its default.

    Returns
    -------
    callable
        The decorator, which sets ``__init__`` on the class and returns it.

    Examples
    --------
    >>> import inspect
    >>> from sklearn_piesn._arguments import extend_parameters, store_arguments
    >>> class Tank:
    ...     def __init__(self, area=28.0, *, outlet=0.071):
    ...         store_arguments(self, locals())
    >>> @extend_parameters(Tank, pump_gain=3.33)
    ... class PumpedTank(Tank):
    ...     pass
    >>> str(inspect.signature(PumpedTank))
    '(area=28.0, *, outlet=0.071, pump_gain=3.33)'
    >>> vars(PumpedTank(30.0, pump_gain=3.0))
    {'area': 30.0, 'outlet': 0.071, 'pump_gain': 3.0}
    """
    import inspect

    inherited = list(inspect.signature(parent.__init__).parameters.values())
    clash = set(extra) & {p.name for p in inherited}
    if clash:
        raise TypeError(f"{parent.__name__} already has the parameters {sorted(clash)}.")
    added = [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=value)
             for name, value in extra.items()]
    signature = inspect.Signature(inherited + added)

    def decorate(cls):
        def __init__(self, *args, **kwargs):
            bound = signature.bind(self, *args, **kwargs)
            bound.apply_defaults()
            store_arguments(self, bound.arguments)

        __init__.__signature__ = signature
        __init__.__qualname__ = f"{cls.__qualname__}.__init__"
        __init__.__module__ = cls.__module__
        cls.__init__ = __init__
        return cls

    return decorate
