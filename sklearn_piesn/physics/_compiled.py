r"""An explicit physics step compiled from the plant's own equations by CasADi.

A hybrid model's free run advances the physics once per network step, often
for one row (one scenario) or a few (candidate readouts, probe segments).
In numpy every operation of a plant's right-hand side on so few numbers costs
about a microsecond of call overhead whatever its size: the four-tank's Euler
step, some thirty operations, took 60-70 us per row on a 2-core machine, about
as much as a whole reservoir step at 400 units.  CasADi evaluates the same
equations, traced once on its symbols through
:func:`sklearn_piesn.systems.namespace` (the path the controller export
takes), as compiled scalar code: under a microsecond per row.

The step is the explicit scheme's closed form,

.. math::

    x_{n+1} = \mathrm{project}\big(G(x_n, u_n)\big)

for a plant (:meth:`~sklearn_piesn.systems.Plant.advance`), or
:math:`x_{n+1} = x_n - F(x_n, x_n, u_n)` for an explicit residual written
with the namespace's functions.  It is used only where it reproduces the
numpy step: :func:`compiled_step` evaluates both on 32 rows around the
linearisation row (spread over two state spans each way, a few over ten) and
keeps the compiled one only if every value agrees to a relative 1e-12 and
every non-finite value is non-finite in both.  It steps up to 32 rows at a
time: a mapped call costs about a microsecond per row and numpy a fixed
overhead, so from some 30 to 100 rows on numpy is as fast or faster.

Where it differs from numpy:

- a row with a non-finite state or input is stepped by numpy, because C's
  ``fmax`` maps NaN to the other argument where ``np.maximum`` keeps it (an
  empty-tank clip would turn a diverged level into 0);
- a NaN or infinity that arises *inside* the step from a finite row, and
  that a ``relu`` or a product by a constant 0 then hides, comes out finite
  here and NaN in numpy (CasADi also simplifies ``0 * x`` to 0 as it traces).
  The check rejects equations that do this within its samples' range (a
  square root of a level that the samples take below 0, say); beyond it the
  difference would remain;
- a row's last bits can depend on whether its call went here or to numpy
  (the number of rows, a non-finite neighbour, the first
  :data:`~sklearn_piesn.physics._step.COMPILE_AFTER` steps of a run), as a
  reservoir's products already depend on the number of rows: 1 ulp per step
  on the ESP, bit for bit on the four-tank and Van der Pol on the machine
  measured.

Without casadi installed, or where the equations do not trace, the numpy
step is used: the same numbers, to rounding, more slowly.
"""

import math
import threading
from dataclasses import dataclass

import numpy as np

from .._backend import symbolic
from .._rollout import stepping_plant

__all__ = ["CompiledStep", "compiled_step", "explicit_step_function", "on_symbols",
           "symbolic_residual"]

#: Relative agreement the compiled step must show with numpy on the samples:
#: the same IEEE operations, so rounding apart (libm's ``pow`` and ``exp`` may
#: differ in the last bit between builds).
_RTOL = 1e-12
#: Sample rows of the check besides the linearisation row, near and far
#: (all of them fit one compiled call), and the state spans they spread over.
_N_NEAR, _N_FAR, _NEAR, _FAR = 23, 8, 2.0, 10.0
#: Row counts whose mapped functions a thread keeps (a fit uses a handful).
_MAX_SIZES = 16
#: Most rows stepped compiled: a mapped call costs about a microsecond per
#: row, numpy's a fixed overhead of its few dozen array operations, and the
#: two cost about the same at 30 to 100 rows (four-tank, Van der Pol, ESP).
_MAX_ROWS = 32


def _import_casadi():
    try:
        import casadi
    except ImportError:
        return None
    return casadi


def on_symbols(equations):
    """``equations()``, evaluated on CasADi symbols, as a flat object array.

    Parameters
    ----------
    equations : callable
        Takes no argument; evaluates the physics on symbols it closes over.

    Returns
    -------
    ndarray of dtype object and shape (n,)

    Raises
    ------
    TypeError
        If they fail there: they are not written with
        :func:`sklearn_piesn.systems.namespace`.

    Examples
    --------
    >>> import casadi
    >>> from sklearn_piesn.physics._compiled import on_symbols
    >>> h = casadi.SX.sym("h")
    >>> f = casadi.Function("f", [h], [casadi.vertcat(*on_symbols(lambda: [2 * h, h + 1]))])
    >>> f(3.0).full().ravel().tolist()
    [6.0, 4.0]
    >>> on_symbols(lambda: [h if h > 0 else 0.0])   # a branch needs a number
    Traceback (most recent call last):
    ...
    TypeError: The physics failed on CasADi symbols ...
    """
    try:
        return np.asarray(equations(), dtype=object).reshape(-1)
    except Exception as err:  # noqa: BLE001 - any failure means: not written for CasADi
        raise TypeError(
            "The physics failed on CasADi symbols "
            f"({type(err).__name__}: {err}). Write its equations with the functions of "
            "sklearn_piesn.systems.namespace (xp.sqrt, xp.relu, xp.stack, ...), as the "
            "built-in plants do, so that numpy, torch and CasADi share them.") from err


def symbolic_residual(residual, x_next, x, u):
    """``F(x_next, x, u)`` on CasADi column symbols (rows as a batch of one), flat.

    Parameters
    ----------
    residual : callable
        ``F(x_next, x, u)`` on rows, written with
        :func:`sklearn_piesn.systems.namespace`.
    x_next, x, u : casadi.SX column vectors

    Returns
    -------
    ndarray of dtype object and shape (n_states,)

    Raises
    ------
    TypeError
        As :func:`on_symbols`.

    Examples
    --------
    >>> import casadi
    >>> from sklearn_piesn.physics._compiled import symbolic_residual
    >>> x_next, x, u = (casadi.SX.sym(n) for n in ("x_next", "x", "u"))
    >>> r = symbolic_residual(lambda a, b, c: a - 0.5 * b - c, x_next, x, u)
    >>> float(casadi.Function("F", [x_next, x, u], [r[0]])(1.0, 2.0, 3.0))
    -3.0
    """
    return on_symbols(lambda: residual(symbolic(x_next)[None], symbolic(x)[None],
                                       symbolic(u)[None]))


def explicit_step_function(residual, n_states, n_inputs, ca):
    """The explicit step ``(s, u) -> s_next`` of a residual as a CasADi ``Function`` (SX).

    A plant residual of an explicit scheme steps as its simulator does
    (:meth:`~sklearn_piesn.systems.Plant.advance`: the scheme's step, then the
    plant's projection into its domain); any other explicit residual
    ``F(x_next, x, u) = x_next - G(x, u)`` gives ``s - F(s, s, u)``.

    Parameters
    ----------
    residual : callable
        The residual as the numpy step evaluates it (a plant residual's numpy
        view where it has one).
    n_states, n_inputs : int
        Sizes of the state and the input.
    ca : module
        casadi.

    Returns
    -------
    casadi.Function
        Inputs ``s`` (``n_states``) and ``u`` (``n_inputs``), output ``s_next``.

    Raises
    ------
    TypeError
        If the equations fail on CasADi symbols (not written with
        :func:`sklearn_piesn.systems.namespace`).

    Examples
    --------
    Euler on the Van der Pol oscillator, :math:`(2, 0) + 0.1 (0, -2)`:

    >>> import casadi
    >>> from sklearn_piesn.systems import VanDerPol
    >>> from sklearn_piesn.physics._compiled import explicit_step_function
    >>> f = explicit_step_function(VanDerPol().residual(0.1), 2, 1, casadi)
    >>> f([2.0, 0.0], [0.0]).full().ravel().tolist()
    [2.0, -0.2]
    """
    s, u = ca.SX.sym("s", n_states), ca.SX.sym("u", n_inputs)
    plant = stepping_plant(residual)
    by_plant = plant is not None
    if by_plant:
        nxt = on_symbols(lambda: plant.advance(symbolic(s), symbolic(u), residual.dt,
                                               residual.scheme))
    else:
        nxt = symbolic_residual(residual, s, s, u)
    if len(nxt) != n_states:
        raise TypeError(f"The physics step gave {len(nxt)} components for {n_states} states.")
    if not by_plant:
        nxt = symbolic(s) - nxt
    out = ca.vertcat(*nxt.tolist())
    return ca.Function("physics", [s, u], [out], ["s", "u"], ["s_next"])


@dataclass
class _Evaluator:
    """A CasADi function of ``n`` rows bound to its own input and output arrays."""

    x: np.ndarray
    u: np.ndarray
    out: np.ndarray
    check: np.ndarray
    call: object
    buffer: object = None


class CompiledStep:
    """``rows(x, u)`` of an explicit physics step, evaluated by CasADi.

    Build it with :func:`compiled_step`, which checks it against numpy.  It
    pickles and copies without its CasADi objects (rebuilt on first use), and
    each thread binds its own buffers.

    Parameters
    ----------
    residual : callable
        As for :func:`explicit_step_function`.
    n_states, n_inputs : int
        Sizes of the state and the input.
    fallback : callable
        The numpy step ``fallback(x, u)``: for rows with non-finite values,
        for more than :data:`_MAX_ROWS` rows, and where casadi is missing.

    Examples
    --------
    Two Euler steps of the Van der Pol oscillator (``mu = 1``, ``dt = 0.1``):
    :math:`(2, 0) + 0.1 (0, -2)` and :math:`(0, 1) + 0.1 (1, 1)`:

    >>> import numpy as np
    >>> from sklearn_piesn.systems import VanDerPol
    >>> from sklearn_piesn.physics._compiled import compiled_step
    >>> plant, residual = VanDerPol(), VanDerPol().residual(0.1)
    >>> step = compiled_step(residual, lambda x, u: plant.advance(x, u, 0.1),
    ...                      np.zeros(2), np.zeros(1), np.ones(2))
    >>> step(np.array([[2.0, 0.0], [0.0, 1.0]]), np.zeros((2, 1)))
    array([[ 2. , -0.2],
           [ 0.1,  1.1]])
    """

    def __init__(self, residual, n_states, n_inputs, fallback):
        self.residual = residual
        self.n_states = int(n_states)
        self.n_inputs = int(n_inputs)
        self.fallback = fallback
        self._function = None
        self._local = threading.local()

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_function"] = None
        state["_local"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._local = threading.local()

    def function(self):
        """The CasADi function of one row (built once).

        Returns
        -------
        casadi.Function
            ``(s, u) -> (s_next, check)``: ``check``, the sum of the row's
            states and inputs, is non-finite exactly when one of them is (a
            finite overflow only sends the row to numpy), which costs no
            numpy call per row.

        Raises
        ------
        ImportError
            Without casadi (a step loaded where it is not installed).
        """
        if self._function is None:
            ca = _import_casadi()
            if ca is None:
                raise ImportError("casadi is not installed")
            f = explicit_step_function(self.residual, self.n_states, self.n_inputs, ca)
            s, u = ca.SX.sym("s", self.n_states), ca.SX.sym("u", self.n_inputs)
            self._function = ca.Function("physics_checked", [s, u],
                                         [f(s, u), ca.sum1(s) + ca.sum1(u)],
                                         ["s", "u"], ["s_next", "check"])
        return self._function

    def _evaluator(self, n):
        sizes = getattr(self._local, "sizes", None)
        if sizes is None or len(sizes) >= _MAX_SIZES and n not in sizes:
            sizes = self._local.sizes = {}
        ev = sizes.get(n)
        if ev is None:
            f = self.function()
            buf, call = (f if n == 1 else f.map(n)).buffer()
            # the buffer must live as long as its call
            ev = _Evaluator(np.empty((n, self.n_states)), np.empty((n, self.n_inputs)),
                            np.empty((n, self.n_states)), np.empty(n), call, buf)
            # CasADi's (n_states, n) column-major blocks are these C-order rows
            buf.set_arg(0, memoryview(ev.x))
            buf.set_arg(1, memoryview(ev.u))
            buf.set_res(0, memoryview(ev.out))
            buf.set_res(1, memoryview(ev.check))
            sizes[n] = ev
        return ev

    def __call__(self, x, u):
        """The states one step after the rows ``x`` under the rows ``u``.

        Parameters
        ----------
        x : ndarray of shape (n_rows, n_states)
        u : ndarray of shape (n_rows, n_inputs) or broadcastable to it

        Returns
        -------
        ndarray of shape (n_rows, n_states)
            A new array.
        """
        n = x.shape[0]
        if n == 0 or n > _MAX_ROWS or self._local is None:
            return self.fallback(x, u)
        try:
            ev = self._evaluator(n)
        except ImportError:
            self._local = None
            return self.fallback(x, u)
        np.copyto(ev.x, x)
        np.copyto(ev.u, u)
        ev.call()
        out = ev.out.copy()
        # one float test per call where every row is finite, the usual case
        if not math.isfinite(ev.check[0] if n == 1 else ev.check.sum()):
            bad = ~np.isfinite(ev.check)
            u_rows = np.broadcast_to(u, x.shape[:1] + u.shape[-1:])
            out[bad] = self.fallback(x[bad], u_rows[bad])
        return out


def _samples(x, u, scale, rng):
    """The row ``(x, u)`` and rows around it, near and far (states in spans, inputs alike)."""
    x = np.asarray(x, dtype=float).reshape(-1)
    u = np.asarray(u, dtype=float).reshape(-1)
    reach = np.repeat([_NEAR, _FAR], [_N_NEAR, _N_FAR])[:, None]
    n = len(reach)
    X = x + reach * np.asarray(scale, dtype=float) * rng.uniform(-1.0, 1.0, (n, len(x)))
    U = u + reach * (np.abs(u) + 1.0) * rng.uniform(-1.0, 1.0, (n, len(u)))
    return np.vstack([x, X]), np.vstack([u, U])


def _agree(a, b, scale):
    finite = np.isfinite(a)
    if not np.array_equal(finite, np.isfinite(b)):
        return False
    tol = _RTOL * (np.abs(a) + np.asarray(scale, dtype=float))
    return bool(np.all(np.abs(a[finite] - b[finite]) <= tol[finite]))


def compiled_step(residual, numpy_rows, x, u, scale):
    """The compiled step of an explicit residual, or None where it would not serve.

    Parameters
    ----------
    residual : callable
        The residual the numpy step evaluates (a plant residual's numpy view
        where it has one).
    numpy_rows : callable
        The numpy step ``numpy_rows(x, u)`` on rows, which the compiled one
        must reproduce, and which steps rows with non-finite values.
    x, u : array-like of shape (n_states,) and (n_inputs,)
        A typical row (the linearisation row of the physics step).
    scale : array-like of shape (n_states,)
        Typical magnitude of each state: the samples' spread and the
        comparison's absolute tolerance.

    Returns
    -------
    CompiledStep or None
        None without casadi, where the equations fail on CasADi symbols, or
        where the two steps disagree on a sample.

    Examples
    --------
    A residual that only numpy can evaluate is not compiled:

    >>> import numpy as np
    >>> from sklearn_piesn.physics._compiled import compiled_step
    >>> def residual(x_next, x, u):
    ...     return x_next - np.clip(x, 0.0, 1.0) - u
    >>> rows = lambda x, u: x - residual(x, x, u)
    >>> compiled_step(residual, rows, np.zeros(1), np.zeros(1), np.ones(1)) is None
    True
    """
    ca = _import_casadi()
    if ca is None:
        return None
    x = np.asarray(x, dtype=float).reshape(-1)
    u = np.asarray(u, dtype=float).reshape(-1)
    step = CompiledStep(residual, len(x), len(u), numpy_rows)
    # a fixed generator: the check must not draw from, or depend on, the
    # caller's random state
    X, U = _samples(x, u, scale, np.random.RandomState(0))
    try:
        step.function()
        with np.errstate(all="ignore"):
            want = numpy_rows(X, U)
            got = step(X, U)
            one = step(X[:1], U[:1])
    except Exception:  # noqa: BLE001 - whatever fails here, numpy steps as before
        return None
    if not (_agree(want, got, scale) and _agree(want[:1], one, scale)):
        return None
    return step
