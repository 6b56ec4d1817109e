"""A tiny numpy/torch dispatch, so each plant's equations are written once.

A right-hand side receives numpy arrays (simulation), torch tensors (physics
loss, with autograd) or numpy arrays of CasADi ``SX`` scalars (the controller
export, :mod:`sklearn_piesn.control`). :func:`namespace` returns an object with the
handful of functions whose spelling differs between the two libraries;
everything else (``+``, ``*``, ``**``, indexing ``y[..., 0]``, builtin
``abs``) already works on both. Users import it from the public
:mod:`sklearn_piesn.systems`.

Importing this module never imports torch or casadi: a tensor (or a CasADi
symbol) can only exist once someone else has imported its library, so each
namespace is built on the first such argument seen.
"""

import sys

import numpy as np

__all__ = ["namespace", "is_tensor", "is_symbolic", "symbolic"]


def is_tensor(x):
    """Return True if ``x`` is a torch tensor.

    torch is looked up in ``sys.modules`` rather than imported: if nobody has
    imported torch, no tensor can exist, and numpy-only users never pay for
    the torch import.
    """
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)


def _casadi_types():
    ca = sys.modules.get("casadi")
    return () if ca is None else (ca.SX, ca.MX, ca.DM)


def is_symbolic(x):
    """Return True if ``x`` is a CasADi expression or a numpy object array of them.

    Like :func:`is_tensor`, casadi is looked up in ``sys.modules``, not
    imported.
    """
    types = _casadi_types()
    if not types:
        return False
    if isinstance(x, types):
        return True
    return (isinstance(x, np.ndarray) and x.dtype == object and x.size > 0
            and isinstance(x.flat[0], types))


def symbolic(v):
    """A CasADi column vector as a numpy object array of its scalar entries.

    The plants' equations index states as ``y[..., i]`` and apply
    elementwise operations to whole arrays, which CasADi matrices do not
    support with numpy's spelling; an object array of ``SX`` scalars does,
    and :func:`namespace` then returns the CasADi functions.

    Parameters
    ----------
    v : casadi.SX of shape (n, 1)

    Returns
    -------
    ndarray of dtype object and shape (n,)

    Examples
    --------
    >>> import casadi as ca
    >>> from sklearn_piesn.systems import VanDerPol
    >>> from sklearn_piesn._backend import symbolic
    >>> y, u = ca.SX.sym("y", 2), ca.SX.sym("u", 1)
    >>> f = ca.Function("f", [y, u], [ca.vertcat(*VanDerPol().rhs(symbolic(y), symbolic(u)))])
    >>> f([2.0, 0.0], [0.0]).full().ravel().tolist()
    [0.0, -2.0]
    """
    out = np.empty(v.numel(), dtype=object)
    for i in range(v.numel()):
        out[i] = v[i]
    return out


def _object(a):
    """``a`` as a numpy object array (a scalar becomes a 0-d one)."""
    if isinstance(a, np.ndarray):
        return a if a.dtype == object else a.astype(object)
    out = np.empty((), dtype=object)
    out[()] = a
    return out


class _NumpyNamespace:
    """numpy spellings of the functions plants need."""

    name = "numpy"
    sqrt = staticmethod(np.sqrt)
    exp = staticmethod(np.exp)
    log = staticmethod(np.log)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    tanh = staticmethod(np.tanh)
    abs = staticmethod(np.abs)

    @staticmethod
    def relu(x):
        return np.maximum(x, 0.0)

    @staticmethod
    def cast(*arrays):
        """Convert every argument to a float numpy array."""
        # float arrays pass through untouched (a list, not a generator: a
        # physics step per network step pays this call)
        return tuple([a if type(a) is np.ndarray and a.dtype is _FLOAT
                      else np.asarray(a, dtype=float) for a in arrays])

    @staticmethod
    def stack(components, axis=-1):
        """Stack the components of dy/dt along a new last axis (``axis=-1``, the only one)."""
        _last_axis(axis)
        first = components[0]
        alike = type(first) is np.ndarray
        if alike:
            shape, dtype = first.shape, first.dtype
            for c in components:
                if type(c) is not np.ndarray or c.shape != shape or c.dtype is not dtype:
                    alike = False
                    break
        if not alike:
            components = [np.asarray(c) for c in components]
            shape = components[0].shape
            if any(c.shape != shape for c in components):
                # a component may not depend on every batched argument
                # (dh1/dt = h2 ignores u), so broadcast before stacking
                components = np.broadcast_arrays(*components)
                shape = components[0].shape
            dtype = np.result_type(*components)
        # filled column by column: the values of np.stack, without its
        # per-call overhead, which a physics step per network step pays
        out = np.empty(shape + (len(components),), dtype=dtype)
        for i, c in enumerate(components):
            out[..., i] = c
        return out

    def __repr__(self):
        return "namespace('numpy')"


class _TorchNamespace:
    """torch spellings of the functions plants need."""

    name = "torch"

    def __init__(self):
        import torch

        self._torch = torch
        self.sqrt = torch.sqrt
        self.exp = torch.exp
        self.log = torch.log
        self.sin = torch.sin
        self.cos = torch.cos
        self.tanh = torch.tanh
        self.abs = torch.abs
        self.relu = torch.relu

    def cast(self, *arrays):
        """Convert every argument to a tensor like the first tensor given."""
        ref = next(a for a in arrays if is_tensor(a))
        dtype = ref.dtype if ref.dtype.is_floating_point else self._torch.get_default_dtype()
        return tuple(
            a if is_tensor(a) and a.dtype == dtype else self._torch.as_tensor(a, dtype=dtype, device=ref.device)
            for a in arrays
        )

    def stack(self, components, axis=-1):
        """Stack the components of dy/dt along a new last axis (``axis=-1``, the only one)."""
        _last_axis(axis)
        ref = next((c for c in components if is_tensor(c)), None)
        if ref is None:
            raise TypeError("stack() needs at least one tensor component")
        components = [
            c if is_tensor(c) else self._torch.as_tensor(c, dtype=ref.dtype, device=ref.device)
            for c in components
        ]
        return self._torch.stack(self._torch.broadcast_tensors(*components), dim=-1)

    def __repr__(self):
        return "namespace('torch')"


class _CasadiNamespace:
    """CasADi spellings of the functions plants need, elementwise on object arrays."""

    name = "casadi"

    def __init__(self):
        import casadi as ca

        symbolic = (ca.SX, ca.MX, ca.DM)

        def each(f):
            elementwise = np.frompyfunc(f, 1, 1)

            def apply(x):
                # a bare CasADi value (``y[..., 0]`` of a one-state plant)
                # would pass through its __array_ufunc__, which casadi 3.8
                # warns about: it takes the CasADi function itself
                return f(x) if isinstance(x, symbolic) else elementwise(x)

            return apply

        self.sqrt, self.exp, self.log = each(ca.sqrt), each(ca.exp), each(ca.log)
        self.sin, self.cos, self.tanh = each(ca.sin), each(ca.cos), each(ca.tanh)
        self.abs = each(ca.fabs)
        # (x + |x|) / 2 is max(x, 0) exactly, and keeps a NaN (a failed solve)
        # where fmax(NaN, 0) would be 0, as numpy's and torch's relu keep it
        self.relu = each(lambda x: 0.5 * (x + ca.fabs(x)))

    @staticmethod
    def cast(*arrays):
        """Every argument as a numpy object array (of CasADi scalars or floats)."""
        return tuple(_object(a) for a in arrays)

    @staticmethod
    def stack(components, axis=-1):
        """Stack the components of dy/dt along a new last axis (broadcast first; ``axis=-1`` only)."""
        _last_axis(axis)
        return np.stack(np.broadcast_arrays(*(_object(c) for c in components)), axis=-1)

    def __repr__(self):
        return "namespace('casadi')"



def _last_axis(axis):
    """Refuse a stacking axis other than the last, which every plant's ``rhs`` stacks along."""
    if axis != -1:
        raise ValueError(
            f"namespace stack() stacks the components of dy/dt along the last axis, one per "
            f"state (y[..., i]); got axis={axis!r}: leave axis out (or pass axis=-1).")

_NUMPY = _NumpyNamespace()
_FLOAT = np.dtype(float)
_TORCH = None
_CASADI = None


def namespace(*arrays):
    """Return the array namespace (numpy or torch) for the given arrays.

    Parameters
    ----------
    *arrays : array-like or torch.Tensor
        If any argument holds CasADi expressions (a numpy object array of
        them, as the controller export passes), the CasADi namespace is
        returned; else if any is a torch tensor, the torch namespace;
        otherwise the numpy one.

    Returns
    -------
    xp : object
        Has ``sqrt, exp, log, sin, cos, tanh, abs, relu``, ``stack(list)``
        (components stacked along a new last axis, broadcast first) and
        ``cast(*arrays)`` (all arguments converted to the namespace's array
        type; numpy arrays become tensors of the first tensor's dtype and
        device).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_piesn.systems import namespace
    >>> xp = namespace(np.zeros(2))
    >>> xp.stack([np.ones(3), 2.0]).shape
    (3, 2)
    """
    global _TORCH, _CASADI
    for a in arrays:
        if type(a) is not np.ndarray or a.dtype.kind != "f":
            break
    else:
        # the simulator's case, once per step: no tensor or symbol to look for
        return _NUMPY
    if any(is_symbolic(a) for a in arrays):
        if _CASADI is None:
            _CASADI = _CasadiNamespace()
        return _CASADI
    if any(is_tensor(a) for a in arrays):
        if _TORCH is None:
            _TORCH = _TorchNamespace()
        return _TORCH
    return _NUMPY
