"""A fitted network as plain data: the reservoir, the readout and the scaling.

:class:`Network` is what every stage that runs the network needs, without the
estimator: the free runs of prediction and scoring, the candidate checks and
the Algorithm-1 refinement of the PI-ESN, and the exports for control
(:mod:`sklearn_piesn.control`).  It is built by the estimators from their
fitted attributes; all of its methods are pure functions of their arguments.
"""

from dataclasses import dataclass

import numpy as np

from ._readout import readout_features, split_readout
from ._reservoir import Reservoir, free_run_states, teacher_forced_states

__all__ = ["Network"]


#: State values per block of :meth:`Network.free_run_outputs` (2 MB of floats).
BLOCK_FLOATS = 2 ** 18


@dataclass(frozen=True)
class Network:
    """The fixed part of an echo state network and how it reads out.

    Attributes
    ----------
    reservoir : Reservoir
        ``W, W_in, W_fb, W_b`` and the leak rate.
    readout_input, fit_intercept : bool
        Which features the readout sees besides the state.
    n_inputs : int
    measured : ndarray of bool of shape (n_network_outputs,)
        Which fed-back outputs are measured.  A history is run by teacher
        forcing the measured outputs, while the network supplies the others
        (its unmeasured states) from its own readout.
    u_offset, u_scale, y_offset, y_scale : ndarray
        The affine scaling ``z = (v - offset) / scale`` of the inputs and of
        the network outputs.
    """

    reservoir: Reservoir
    readout_input: bool
    fit_intercept: bool
    n_inputs: int
    measured: np.ndarray
    u_offset: np.ndarray
    u_scale: np.ndarray
    y_offset: np.ndarray
    y_scale: np.ndarray

    @property
    def n_units(self):
        return self.reservoir.n_units

    @property
    def n_outputs(self):
        return len(self.measured)

    @property
    def all_measured(self):
        return bool(np.all(self.measured))

    def features(self, X, U_s):
        """Readout features of states ``X`` under scaled inputs ``U_s``."""
        return readout_features(X, U_s, self.readout_input, self.fit_intercept)

    def readout(self, W_out):
        return split_readout(W_out, self.n_units, self.n_inputs, self.readout_input,
                             self.fit_intercept)

    def free_run(self, U_s, x0, y_prev, W_out):
        """Free run (scaled, time first); returns states and outputs."""
        X = free_run_states(U_s, self.reservoir, self.readout(W_out), x0, y_prev)
        return X, self.features(X, U_s) @ W_out.T

    def free_run_outputs(self, U_s, x0, y_prev, W_out, block_floats=BLOCK_FLOATS):
        """The outputs of :meth:`free_run` alone, computed block by block in time.

        A batch's states (steps x scenarios x N_x floats: 960 MB for 100
        scenarios of 4,000 steps at N_x = 300), and the drive precomputed
        beside them, are never held at once: each block of steps runs from
        the last state and output of the block before, which continues the
        run exactly (the first step of a block feeds back the previous
        block's last output), and only its outputs are kept.  The blocks hold
        about ``block_floats`` state values, so they stay in cache.
        """
        n_steps = U_s.shape[0]
        per_step = self.n_units * (U_s.shape[1] if U_s.ndim == 3 else 1)
        block = max(1, int(block_floats // per_step))
        if n_steps <= block:
            return self.free_run(U_s, x0, y_prev, W_out)[1]
        out = []
        x, y = x0, y_prev
        for start in range(0, n_steps, block):
            X, Y = self.free_run(U_s[start:start + block], x, y, W_out)
            out.append(Y)
            x, y = X[-1], Y[-1]
        return np.concatenate(out, axis=0)

    def warm_up(self, U_s, Y_s, W_out, x0=None, y0=None):
        """State and last fed-back output after a measured history (scaled).

        Measured outputs are teacher-forced; unmeasured ones (the columns of
        ``Y_s`` for them are ignored) are the network's own predictions.
        ``U_s`` is (n_steps, n_inputs) or (n_steps, n_scenarios, n_inputs).

        Returns
        -------
        x : ndarray of shape (N_x,) or (n_scenarios, N_x)
        y : ndarray of shape (n_outputs,) or (n_scenarios, n_outputs)
            The output to feed back at the next step: measured where measured.
        """
        batch = U_s.shape[1:-1]
        x0 = np.zeros(batch + (self.n_units,)) if x0 is None else x0
        y0 = np.zeros(batch + (self.n_outputs,)) if y0 is None else y0
        if len(U_s) == 0:
            return x0, y0
        if self.all_measured:
            X = teacher_forced_states(U_s, Y_s, self.reservoir, x0, y0)
            return X[-1], Y_s[-1]
        X = free_run_states(U_s, self.reservoir, self.readout(W_out), x0, y0,
                            Y_measured=Y_s, closed=~self.measured)
        y = self.features(X[-1], U_s[-1]) @ W_out.T
        y[..., self.measured] = Y_s[-1][..., self.measured]
        return X[-1], y

    def to_physical_outputs(self, Y_s):
        return Y_s * self.y_scale + self.y_offset

    def to_scaled_outputs(self, Y):
        return (Y - self.y_offset) / self.y_scale

    def to_scaled_inputs(self, U):
        return (U - self.u_offset) / self.u_scale
