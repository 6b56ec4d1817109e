r"""A plant's equations with a linear error term whose coefficients are parameters.

Where a plant's equations miss a term (a leak, a friction, an offset), the
missing part of the right-hand side is, to first order about the operating
region, linear in the state and the input.  :func:`with_linear_error`
returns the plant with that term added,

.. math::

    \dot s_i = f_i(s, u; \theta) + r_i \Big( \sum_j e_{ij}\, z_j(s) +
        \sum_k e_{i,k}\, z_k(u) + e_{i,1} \Big), \qquad
    z(v) = \frac{v - c_v}{r_v / 2},

with :math:`c_v` the centre and :math:`r_v` the span of each state's and
input's range, so that a coefficient of 1 is a rate of one span of the state
per unit of time at the edge of the range.  Every coefficient ``e`` is a
scalar constructor argument (``error_<state>_<state or input>`` and
``error_<state>_1``), 0 by default, so that the plant is the original one
until they are estimated: ``residual(dt, estimate=linear_error_names(plant))``
makes them trainable like any physical parameter, and the output-error
multiple shooting of :mod:`sklearn_piesn._estimation` fits them with the
plant's own uncertain parameters.  :class:`~sklearn_piesn.HybridESNRegressor`
does so itself (``error_term="linear"``) and lets its rule choose.

The new plant's class is a subclass of the plant's own, made once per class;
its instances pickle (by the class they were made from) and clone as any
plant does.  The class itself is made at run time and has no importable
name, so pickle an instance, not the class.
"""

import inspect
import re
from typing import NamedTuple

import numpy as np

from .._backend import namespace

__all__ = ["linear_error_names", "with_linear_error"]

#: Plant classes with the linear error term, by the class they extend.
_CLASSES = {}
#: The constructor arguments that hold the scalings' ranges.
_RANGES = ("error_state_range", "error_input_range")


def _identifier(name, fallback):
    """``name`` as the part of an argument name (letters, digits, ``_``)."""
    out = re.sub(r"\W", "_", str(name))
    return out if out and out.isidentifier() and not out.startswith("_") else fallback


def _built(states, inputs):
    return [f"error_{row}_{col}" for row in states for col in states + inputs + ["1"]]


def _feature_names(plant):
    states = [_identifier(n, f"s{j}") for j, n in enumerate(plant.state_names)]
    inputs = [_identifier(n, f"u{k}") for k, n in enumerate(plant.input_names)]
    names = _built(states, inputs)
    if len(set(states + inputs)) < len(states) + len(inputs) or len(set(names)) < len(names):
        # names that read alike as identifiers, or whose joins do (states a
        # and a_b, inputs b_c and c: error_a_b_c twice): positions instead
        states = [f"s{j}" for j in range(len(states))]
        inputs = [f"u{k}" for k in range(len(inputs))]
    return states, inputs


def linear_error_names(plant):
    """The error term's coefficients, row by row: ``error_<state>_<feature>``.

    Parameters
    ----------
    plant : Plant
        A plant, with or without the error term.

    Returns
    -------
    list of str
        For every state ``i`` (a row): one coefficient per state, one per
        input, then the constant (``error_<state>_1``).  A name that is not
        an identifier is replaced by its position (``s0``, ``u1``).

    Examples
    --------
    >>> from sklearn_piesn.systems import VanDerPol, linear_error_names
    >>> linear_error_names(VanDerPol())
    ['error_h1_h1', 'error_h1_h2', 'error_h1_u', 'error_h1_1', 'error_h2_h1', 'error_h2_h2', 'error_h2_u', 'error_h2_1']
    """
    return _built(*_feature_names(plant))


def _range(value, n, name):
    r = np.asarray(value, dtype=float)
    if r.shape != (2, n) or not np.all(np.isfinite(r)):
        raise ValueError(f"{name} must be a finite array of shape (2, {n}) (lows, highs), got "
                         f"{value!r}.")
    return r


def _linear_error_class(base, names, n_s, n_u):
    """The subclass of ``base`` with the error term's coefficients ``names`` (made once)."""
    key = (base, tuple(names), n_s, n_u)
    if key in _CLASSES:
        return _CLASSES[key]
    own = [p for p in inspect.signature(base.__init__).parameters.values()
           if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    clash = sorted({p.name for p in own} & set(names + list(_RANGES)))
    if clash:
        raise ValueError(f"{base.__name__} already has parameters named {clash}; the linear "
                         "error term needs these names for its own.")

    def __init__(self, *, error_state_range=None, error_input_range=None, **kwargs):
        coefficients = {n: kwargs.pop(n, 0.0) for n in names}
        base.__init__(self, **kwargs)
        self.error_state_range = error_state_range
        self.error_input_range = error_input_range
        for n, v in coefficients.items():
            setattr(self, n, v)

    # scikit-learn reads a plant's parameters from its constructor's signature
    kw = inspect.Parameter.KEYWORD_ONLY
    __init__.__signature__ = inspect.Signature(
        [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
        + [p.replace(kind=kw) for p in own]
        + [inspect.Parameter(n, kw, default=None) for n in _RANGES]
        + [inspect.Parameter(n, kw, default=0.0) for n in names])

    def rhs(self, y, u):
        f = base.rhs(self, y, u)
        term = self.__dict__.get("_error_cache")
        if term is None:
            term = self.__dict__["_error_cache"] = _Term.of(self, names, n_s, n_u)
        if isinstance(f, np.ndarray) and term.matrix is not None:
            # numpy with plain coefficients (a simulation, the shooting's
            # numpy passes): the term folded into ``A_s y + A_u u + b``, two
            # products for every row (a solver's rhs(y, u) may pass the
            # inputs of one instant for many states: matmul broadcasts)
            return f + (y @ term.matrix[0] + u @ term.matrix[1] + term.matrix[2])
        return _term_by_term(f, y, u, term.coefficients, term.centre, term.half, term.span,
                             namespace(y, u))

    def __setattr__(self, name, value):
        # the term is read from the attributes once, then kept until one is set
        self.__dict__.pop("_error_cache", None)
        base.__setattr__(self, name, value)

    def __reduce__(self):
        # pickled by the class it extends, which is importable by name
        return _rebuild, (key, self.get_params(deep=False))

    def __copy__(self):
        # what PlantResidual.plant_at makes at every trial point of the
        # multiple shooting: the attributes, not a rebuild through the
        # constructor
        other = cls.__new__(cls)
        other.__dict__.update(self.__dict__)
        return other

    cls = type(f"{base.__name__}WithLinearError", (base,), {
        "__init__": __init__, "rhs": rhs, "__setattr__": __setattr__, "__reduce__": __reduce__, "__copy__": __copy__,
        "_error_base": base,
        "__module__": base.__module__,
        "__doc__": (f":class:`{base.__name__}` with a linear error term "
                    "(:func:`sklearn_piesn.systems.with_linear_error`)."),
    })
    _CLASSES[key] = cls
    return cls


class _Term(NamedTuple):
    """The error term's constants as a plant's attributes give them (validated once)."""

    coefficients: list
    # (A_s.T, A_u.T, b) in floats, shapes (n_s, n_s), (n_u, n_s), (n_s,); for a
    # batch of P plants (P, n_s, n_s), (P, n_u, n_s), (P, 1, n_s); None where a
    # coefficient is a tensor or a symbol
    matrix: object
    centre: np.ndarray
    half: np.ndarray
    span: np.ndarray

    @classmethod
    def of(cls, plant, names, n_s, n_u):
        s_lo, s_hi = _range(plant.error_state_range, n_s, "error_state_range")
        u_lo, u_hi = _range(plant.error_input_range, n_u, "error_input_range")
        half = np.concatenate([s_hi - s_lo, u_hi - u_lo]) / 2
        centre = np.concatenate([s_hi + s_lo, u_hi + u_lo]) / 2
        span = s_hi - s_lo
        E = [getattr(plant, n) for n in names]
        E_m = _coefficient_matrix(E, n_s)
        matrix = None
        if E_m is not None:
            # span_i (sum_j e_ij (x_j - c_j) / h_j + e_i1) = A x + b; a column
            # without a span (held constant) contributes nothing
            inv = np.divide(1.0, half, out=np.zeros_like(half), where=half > 0)
            A = span[:, None] * E_m[..., :-1] * inv
            b = span * E_m[..., -1] - A @ centre
            A_s, A_u = np.swapaxes(A[..., :n_s], -1, -2), np.swapaxes(A[..., n_s:], -1, -2)
            matrix = (np.ascontiguousarray(A_s), np.ascontiguousarray(A_u),
                      b if b.ndim == 1 else b[:, None, :])
        return cls(E, matrix, centre, half, span)


def _coefficient_matrix(E, n_s):
    """The coefficients as a float matrix (n_s, width), or None to add them term by term.

    A batch of plants (:meth:`~sklearn_piesn.systems.PlantResidual.plant_at`
    with arrays: coefficients of shape ``(P, 1)`` beside plain floats) gives
    ``(P, n_s, width)``.  None where a coefficient is a tensor, a symbol, an
    int, or an array of another shape: the term-by-term sum handles them.
    """
    if all(isinstance(e, float) for e in E):
        return np.array(E).reshape(n_s, -1)
    shapes = {e.shape for e in E if isinstance(e, np.ndarray)}
    if len(shapes) != 1 or not all(isinstance(e, (float, np.ndarray)) for e in E):
        return None
    (shape,) = shapes
    if len(shape) != 2 or shape[1] != 1:
        return None
    columns = [np.broadcast_to(np.asarray(e, dtype=float), shape)[:, 0] for e in E]
    return np.stack(columns, axis=-1).reshape(shape[0], n_s, -1)


def _term_by_term(f, y, u, E, centre, half, span, xp):
    """The error term added one coefficient at a time (torch tensors, CasADi symbols)."""
    n_s = len(span)
    columns = [y[..., j] for j in range(n_s)] + [u[..., k] for k in range(len(centre) - n_s)]
    # a state or input without a span (held constant) is the constant's column
    z = [(c - centre[j]) / half[j] if half[j] > 0 else None for j, c in enumerate(columns)]
    width = len(z) + 1
    rows = []
    for i in range(n_s):
        term = None
        for j in range(width):
            e = E[i * width + j]
            feature = 1.0 if j == width - 1 else z[j]
            if feature is None or (isinstance(e, float) and e == 0.0):
                continue  # a zero that is not estimated costs nothing
            part = e * feature
            term = part if term is None else term + part
        rows.append(f[..., i] if term is None else f[..., i] + span[i] * term)
    return xp.stack(rows)


def _rebuild(key, params):
    base, names, n_s, n_u = key
    return _linear_error_class(base, list(names), n_s, n_u)(**params)


def with_linear_error(plant, state_range, input_range):
    r"""The plant with a linear error term added to its equations, coefficients 0.

    Parameters
    ----------
    plant : Plant
        The user's plant, its parameters as they are (the new plant starts
        from them).
    state_range : array-like of shape (2, n_states)
        Lows and highs of the states where the plant operates (the scaling
        :math:`z(s)`; e.g. the record's range).
    input_range : array-like of shape (2, n_inputs)
        The same for the inputs.

    Returns
    -------
    Plant
        An instance of a subclass of ``type(plant)`` with the plant's
        parameters, the two ranges and every coefficient of
        :func:`linear_error_names` (all 0) as constructor arguments; its
        ``rhs`` is the plant's plus the term of the module.  Estimate the
        coefficients with ``plant.residual(dt, estimate=names, bounds={name:
        (-inf, inf)})`` (an error term has either sign).

    Examples
    --------
    A leak that the equations miss, ``-0.2 h`` on a range of 0 to 10, is
    ``-1 - z(h)`` (``h = 5 + 5 z``), one span (10) times ``-0.1 - 0.1 z``:

    >>> import numpy as np
    >>> from sklearn_piesn.systems import Plant, with_linear_error
    >>> class Tank(Plant):
    ...     state_names, state_units = ("h",), ("m",)
    ...     input_names, input_units = ("q",), ("m/s",)
    ...     def rhs(self, y, u):
    ...         return u
    >>> aug = with_linear_error(Tank(), state_range=[[0.0], [10.0]], input_range=[[0.0], [1.0]])
    >>> aug = aug.set_params(error_h_h=-0.1, error_h_1=-0.1)
    >>> aug.rhs(np.array([[10.0]]), np.array([[1.0]]))    # 1 - 0.2 x 10
    array([[-1.]])
    >>> type(aug).__name__, isinstance(aug, Tank)
    ('TankWithLinearError', True)
    """
    base = type(plant)
    if hasattr(base, "_error_base"):
        raise ValueError("plant has a linear error term already.")
    cls = _linear_error_class(base, linear_error_names(plant), len(plant.state_names),
                              len(plant.input_names))
    s = _range(state_range, len(plant.state_names), "state_range")
    u = _range(input_range, len(plant.input_names), "input_range")
    return cls(**plant.get_params(deep=False), error_state_range=s, error_input_range=u)
