"""The hybrid network: the physics as the backbone, a reservoir learns its error.

A hybrid model advances the plant's physics :math:`\\Phi` (the residual solved
for one step, :class:`~sklearn_piesn.physics._step.PhysicsStep`) and an echo
state network side by side.  With ``s`` the full state (measured and
unmeasured), ``z = (s - o) / c`` its scaled value, ``C`` the selection of the
measured states and ``x`` the reservoir state, one step of the free run is

.. math::

    p[n] = \\Phi(\\hat s[n-1], u[n-1]), \\\\
    x[n] = (1 - \\alpha) x[n-1] + \\alpha \\tanh\\big(W^{in} u[n] + W x[n-1]
           + W^{fb} C \\hat z[n-1] + W^{p} z(p[n]) + W^{b}\\big), \\\\
    C \\hat z[n] = C z(p[n]) + W^{out} \\phi[n], \\qquad
    \\phi[n] = [x[n];\\, z(p[n]);\\, u[n];\\, 1]

and the unmeasured states are the physics' own, :math:`(I - C)\\hat s[n] =
(I - C) p[n]`.  The variants (Duncan et al. 2023; Pathak et al. 2018) differ
in where the physics enters:

``"output"``
    The readout sees the physics prediction and corrects it (``W^p = 0``).
``"full"``
    Also the reservoir is driven by it.
``"input"``
    Only the reservoir is driven by it; the readout predicts the measured
    states directly (no backbone: :math:`C \\hat z = W^{out} \\phi` with
    ``phi = [x; u; 1]``).
``"parallel"``
    The physics is simulated alone, :math:`p[n] = \\Phi(p[n-1], u[n-1])`,
    nothing measured is fed back (``W^{fb} = 0``), and the reservoir driven by
    the inputs and the simulation learns its error.  Noise on the
    measurements can then not be amplified by a feedback loop.

Teacher forcing (training) puts the measured (and, for unmeasured states,
reconstructed) states in place of :math:`\\hat s[n-1]`, so every regression row
of the feedback variants comes from one batched physics step; the parallel
variant is its own teacher.  Everything here is plain data and pure functions
of it, batched over any number of rows (scenarios, candidate readouts, probe
segments): the reservoir step is one matrix product for all of them.
"""

from dataclasses import dataclass

import numpy as np

from .._readout import readout_features
from .._reservoir import Reservoir, run_states

__all__ = ["VARIANTS", "AUTO_VARIANTS", "HybridNetwork", "RunState", "TrainingRows"]

#: The hybrid variants, in the order the selection rule lists them.
VARIANTS = ("output", "full", "input", "parallel")
#: The variants ``hybrid="auto"`` tries: all but the input hybrid, which has
#: no physics backbone.  In the full mismatch study (10 reservoirs per
#: scenario) it won three runs and was the worst model in each: ESP exact
#: physics 0.0066 against the physics' 2.2e-6, ESP with a term missing 0.023
#: against 0.0016 (Duncan et al. 2023 find it degrades the same way where
#: the physics is wrong).  It stays available by name.
AUTO_VARIANTS = ("output", "full", "parallel")
#: Floats of run states a parallel run stores before it applies the readout
#: to them (8 MB).
_READ_BLOCK = 2 ** 20
#: Largest input drive (steps x rows x N_x floats, 16 MB) a free run
#: computes for all its steps at once; above it, step by step.
_DRIVE_FLOATS = 2 ** 21


@dataclass(frozen=True)
class RunState:
    """Where a run stands after a step, for a batch of rows.

    Attributes
    ----------
    x : ndarray of shape (n_rows, N_x)
        Reservoir state.
    s : ndarray of shape (n_rows, n_states)
        The last state (physical units): the model's own, or for the
        parallel variant the physics simulation's.
    u : ndarray of shape (n_rows, n_inputs)
        The last input (physical units), which drives the next physics step.
    """

    x: np.ndarray
    s: np.ndarray
    u: np.ndarray

    def repeat(self, k):
        """Every row ``k`` times in a row (row ``i`` becomes rows ``k i .. k i + k - 1``)."""
        return RunState(*(np.repeat(a, k, axis=0) for a in (self.x, self.s, self.u)))


@dataclass(frozen=True)
class TrainingRows:
    """Regression rows of one teacher-forced sequence (scaled units).

    Attributes
    ----------
    features : ndarray of shape (n_rows, n_features)
        ``phi[n]`` after the washout.
    targets : ndarray of shape (n_rows, n_observed)
        What ``W_out phi[n]`` is fitted to: the measured states' error of the
        physics prediction (the backbone variants) or the measured states.
    physics : ndarray of shape (n_rows, n_observed)
        The scaled physics prediction ``C z(p[n])`` of the same rows.
    """

    features: np.ndarray
    targets: np.ndarray
    physics: np.ndarray


@dataclass(frozen=True)
class HybridNetwork:
    """The fixed part of a hybrid model (see the module).

    Attributes
    ----------
    variant : {"output", "full", "input", "parallel"}
    reservoir : Reservoir
        ``W, W_in, W_fb, W_b`` and the leak rate; ``W_fb`` covers the
        measured states (the plain ESN's feedback matrix).
    W_p : ndarray of shape (N_x, n_states)
        Weights of the scaled physics prediction in the reservoir's drive.
    physics : PhysicsStep
    observed : ndarray of int
        The measured states.
    u_offset, u_scale : ndarray of shape (n_inputs,)
    s_offset, s_scale : ndarray of shape (n_states,)
        The scalings ``z = (v - offset) / scale`` of inputs and states.
    readout_input, fit_intercept : bool
        Whether ``phi`` holds the scaled input and a constant.
    warm_up_steps : int, default=50
        Steps of a history the parallel variant warms up over (the washout:
        what its training sequences drop before their first row).
    """

    variant: str
    reservoir: Reservoir
    W_p: np.ndarray
    physics: object
    observed: np.ndarray
    u_offset: np.ndarray
    u_scale: np.ndarray
    s_offset: np.ndarray
    s_scale: np.ndarray
    readout_input: bool
    fit_intercept: bool
    warm_up_steps: int = 50

    # ------------------------------------------------------------ pieces
    @property
    def backbone(self):
        """Whether the physics prediction is the output's backbone."""
        return self.variant != "input"

    @property
    def feedback(self):
        """Whether the model's own measured states are fed back."""
        return self.variant != "parallel"

    @property
    def physics_drives_reservoir(self):
        return self.variant in ("full", "input", "parallel")

    @property
    def n_features(self):
        n = self.reservoir.n_units + (len(self.s_scale) if self.backbone else 0)
        return n + self.readout_input * len(self.u_scale) + self.fit_intercept

    def _z(self, s):
        return (s - self.s_offset) / self.s_scale

    def _features(self, X, Z_p, U_s):
        parts = [X, Z_p] if self.backbone else [X]
        return readout_features(np.concatenate(parts, axis=-1), U_s, self.readout_input,
                                self.fit_intercept)

    def _drive(self, U_s, Z_fed, Z_p):
        """The state-independent part of the reservoir's drive."""
        res = self.reservoir
        drive = U_s @ res.W_in.T + res.W_b
        if self.feedback:
            drive = drive + Z_fed[..., self.observed] @ res.W_fb.T
        if self.physics_drives_reservoir:
            drive = drive + Z_p @ self.W_p.T
        return drive

    # ------------------------------------------------------------ training
    def teacher_forced_rows(self, U, S, washout, noise=None):
        """Regression rows of one measured sequence.

        Parameters
        ----------
        U : ndarray of shape (n_steps, n_inputs)
            Inputs, physical units.
        S : ndarray of shape (n_steps, n_states)
            Every state along the sequence: measured, and reconstructed where
            unmeasured.
        washout : int
            Leading rows left out of the regression (at least 1: the first
            row has no physics prediction).
        noise : ndarray of shape (n_steps, n_observed), optional
            Scaled noise on the measured states before they are fed back and
            stepped by the physics (the ``feedback_noise`` regulariser).

        Returns
        -------
        TrainingRows
        """
        if self.feedback:
            X, P = self._teacher_forced(U, S, noise)
        else:
            X, P = self._parallel_states(U, S[0])
        U_s = (U - self.u_offset) / self.u_scale
        Z_p = self._z(P)
        skip = max(int(washout), 1)
        obs = self.observed
        Z_obs = self._z(S)[skip:, obs]
        phys = Z_p[skip:, obs]
        targets = Z_obs - phys if self.backbone else Z_obs
        return TrainingRows(self._features(X[skip:], Z_p[skip:], U_s[skip:]), targets, phys)

    def _teacher_forced(self, U, S, noise=None):
        """Reservoir states and physics predictions with the states ``S`` fed back."""
        prev = S[:-1].copy()
        if noise is not None:
            prev[:, self.observed] += noise[:-1] * self.s_scale[self.observed]
        P = np.vstack([S[:1], self.physics(prev, U[:-1])])
        Z_fed = np.vstack([np.zeros((1, S.shape[1])), self._z(prev)])
        U_s = (U - self.u_offset) / self.u_scale
        X = run_states(self._drive(U_s, Z_fed, self._z(P)), self.reservoir.W,
                       self.reservoir.leak_rate, np.zeros(self.reservoir.n_units))
        return X, P

    def _parallel_states(self, U, s0):
        """Reservoir states and physics simulation of the parallel variant from ``s0``."""
        P = np.empty((len(U), len(s0)))
        P[0] = s0
        for n in range(1, len(U)):
            P[n] = self.physics(P[n - 1:n], U[n - 1:n])[0]
        U_s = (U - self.u_offset) / self.u_scale
        X = run_states(self._drive(U_s, None, self._z(P)), self.reservoir.W,
                       self.reservoir.leak_rate, np.zeros(self.reservoir.n_units))
        return X, P

    # ------------------------------------------------------------ running
    def warm_up(self, U_past, S_past):
        """The run state after a measured history (one row).

        The feedback variants are teacher-forced with the history's states.
        The parallel variant starts as a training sequence does, with a zero
        reservoir and the physics simulated from a measured state: that of
        the last ``warm_up_steps`` steps of the history, so the simulation
        that continues into the future starts close to its end (a
        simulation from the start of a long history would carry its whole
        drift, an oscillator's phase above all, into the prediction).

        Parameters
        ----------
        U_past : ndarray of shape (n_past, n_inputs)
        S_past : ndarray of shape (n_past, n_states)
            Every state over the history (unmeasured ones estimated).

        Returns
        -------
        RunState
            With one row.
        """
        if self.feedback:
            X, _ = self._teacher_forced(U_past, S_past)
            return RunState(X[-1:].copy(), S_past[-1:].copy(), U_past[-1:].copy())
        k = min(max(int(self.warm_up_steps), 1), len(S_past))
        X, P = self._parallel_states(U_past[-k:], S_past[-k])
        return RunState(X[-1:].copy(), P[-1:].copy(), U_past[-1:].copy())

    def run(self, W_out, state, U):
        """Free run from ``state`` over ``U``, every row with its own inputs.

        Parameters
        ----------
        W_out : ndarray of shape (n_observed, n_features) or (n_rows, n_observed, n_features)
            One readout for every row, or one per row.
        state : RunState
            With ``n_rows`` rows.
        U : ndarray of shape (n_steps, n_rows, n_inputs)
            Inputs, physical units, time first.

        Returns
        -------
        S : ndarray of shape (n_steps, n_rows, n_states)
            The model's states (physical units).
        P : ndarray of shape (n_steps, n_rows, n_states)
            The physics prediction of each step.
        end : RunState
        """
        if not self.feedback:
            return self._run_parallel(W_out, state, U)
        n_steps = U.shape[0]
        shape = (n_steps,) + state.s.shape
        S, P = np.empty(shape), np.empty(shape)
        lay = _RunLayout.of(self, W_out)
        U_s = (U - self.u_offset) / self.u_scale
        # what does not depend on the state, for every step at once (the
        # input's drive, the readout's input and intercept terms and the
        # scalings' offsets), per step instead where a batch's drive
        # (steps x rows x N_x floats) would be large
        small = U_s.shape[0] * U_s.shape[1] * lay.n_x <= _DRIVE_FLOATS
        W_in_T = self.reservoir.W_in.T
        U_drive = U_s @ W_in_T + lay.drive_offset if small else None
        out_offset = lay.output_offset(U_s)
        obs, every = self.observed, lay.every
        keep, leak = lay.keep, lay.leak
        # the run's whole state in one row vector per row: the reservoir, the
        # physics prediction and the fed-back measured states side by side,
        # so that the reservoir's drive and the readout are one product each
        # (the parallel variant, which feeds nothing back, has its own run)
        v = np.zeros((state.s.shape[0], lay.width))
        x = v[:, lay.x]
        x[...] = state.x
        v_fed = v[:, lay.fed]
        v_fed[...] = state.s[:, obs]
        v_drive, v_read = v[:, lay.drive], v[:, lay.read]
        v_p = v[:, lay.p]
        v_read_col = v_read[:, :, None]
        M_drive, W_read, per_row = lay.M_drive, lay.W_read, lay.per_row
        W_read_T = None if per_row else np.ascontiguousarray(W_read.T)
        drive = np.empty(x.shape)
        n_rows = x.shape[0]
        by_row = n_rows in (2, 3)
        y_obs = None if every else np.empty(state.s.shape[:1] + (len(obs),))
        step = self.physics.rows
        s = state.s.copy()
        u = np.broadcast_to(state.u, state.s.shape[:1] + state.u.shape[1:]).copy()
        with np.errstate(all="ignore"):
            for n in range(n_steps):
                p = step(s, u)
                P[n] = p
                v_p[...] = p
                _reservoir_step(x, v_drive, M_drive, drive, by_row, keep, leak,
                                U_drive[n] if small else U_s[n] @ W_in_T + lay.drive_offset)
                out = S[n]
                y = out if every else y_obs
                if per_row:
                    np.matmul(W_read, v_read_col, out=y[:, :, None])
                else:
                    np.dot(v_read, W_read_T, out=y)
                y += out_offset[n]
                if not every:
                    out[...] = p
                    out[:, obs] = y
                v_fed[...] = y
                s = out
                u = U[n]
        return S, P, RunState(x.copy(), s.copy(), u.copy())

    def _run_parallel(self, W_out, state, U):
        """:meth:`run` of the parallel variant: the readout after the runs, shared runs once.

        Nothing measured is fed back, so the reservoir and the physics do not
        depend on the readout: rows that start alike and see the same inputs
        (one run scored at every ridge, or probed for several readouts) are
        one run, and the readout is applied to the stored run states in
        blocks of steps, one product per block instead of one per step.
        """
        n_steps, n_rows = U.shape[0], state.s.shape[0]
        x0, s0, u0 = (np.broadcast_to(a, (n_rows,) + a.shape[1:])
                      for a in (state.x, state.s, state.u))
        if n_steps == 0:
            empty = np.empty((0,) + state.s.shape)
            return empty, empty.copy(), RunState(x0.copy(), s0.copy(), u0.copy())
        lay = _RunLayout.of(self, W_out)
        key = np.concatenate([x0, s0, u0, U.transpose(1, 0, 2).reshape(n_rows, -1)], axis=1)
        first, inverse = _distinct_rows(key)
        n_run = len(first)
        U_s = (U - self.u_offset) / self.u_scale
        v = np.zeros((n_run, lay.width))
        x, v_p = v[:, lay.x], v[:, lay.p]
        x[...] = x0[first]
        v_drive = v[:, lay.drive]
        drive = np.empty(x.shape)
        by_row = n_run in (2, 3)
        s, u = s0[first].copy(), u0[first].copy()
        U_run = U[:, first]
        W_in_T = self.reservoir.W_in.T
        # the input's drive for every step at once, per step where that
        # would be large (as in the feedback run)
        small = n_steps * n_run * lay.n_x <= _DRIVE_FLOATS
        U_drive = U_s[:, first] @ W_in_T + lay.drive_offset if small else None
        step = self.physics.rows
        keep, leak = lay.keep, lay.leak
        # the readout waits for a block of steps (one product for all of
        # them), but a whole long batch's run states would not fit in memory
        block = max(1, min(n_steps, _READ_BLOCK // max(n_rows * lay.width, 1)))
        V = np.empty((block, n_run, lay.width))
        P_run = np.empty((n_steps, n_run, len(self.s_scale)))
        S = np.empty((n_steps,) + state.s.shape)
        with np.errstate(all="ignore"):
            for n in range(n_steps):
                p = step(s, u)
                P_run[n] = p
                v_p[...] = p
                _reservoir_step(x, v_drive, lay.M_drive, drive, by_row, keep, leak,
                                U_drive[n] if small
                                else U_s[n, first] @ W_in_T + lay.drive_offset)
                V[n % block] = v
                s, u = p, U_run[n]
                if n % block == block - 1 or n == n_steps - 1:
                    t0 = n - n % block
                    self._read_block(lay, V[:n - t0 + 1], inverse, U_s[t0:n + 1],
                                     P_run[t0:n + 1], S[t0:n + 1])
        P = P_run[:, inverse]
        return S, P, RunState(x[inverse].copy(), s[inverse].copy(), U[-1].copy())

    def _read_block(self, lay, V, inverse, U_s, P, out):
        """The readout of a block of a parallel run's steps into ``out``, row by row."""
        V_rows = V[:, inverse, lay.read]
        if lay.per_row:
            # (rows, steps, width) @ (rows, width, observed)
            y = np.matmul(V_rows.transpose(1, 0, 2),
                          lay.W_read.transpose(0, 2, 1)).transpose(1, 0, 2)
        else:
            y = V_rows @ lay.W_read.T
        y = y + lay.output_offset(U_s)
        if lay.every:
            out[...] = y
        else:
            out[...] = P[:, inverse]
            out[..., self.observed] = y


def _distinct_rows(key):
    """The first of each distinct row of ``key``, and which of them each row is.

    Rows are compared by their bytes: a hash per row, where ``np.unique``
    over rows of thousands of columns sorts them as records (40 ms for the
    rule's probes of one four-tank fit).
    """
    seen, first = {}, []
    inverse = np.empty(len(key), dtype=int)
    for i, row in enumerate(np.ascontiguousarray(key)):
        j = inverse[i] = seen.setdefault(row.tobytes(), len(first))
        if j == len(first):  # a row not seen before
            first.append(i)
    return np.asarray(first, dtype=int), inverse


def _reservoir_step(x, v_drive, M_drive, drive, by_row, keep, leak, u_drive):
    """``x <- keep x + leak tanh(v_drive M_drive + u_drive)``, in place on ``x``.

    ``v_drive`` holds what drives the reservoir (``x`` itself among it),
    ``drive`` is scratch of the shape of ``x``.  With two or three rows (the
    rule's probes of its closest candidates) one matrix-vector product per
    row measured 1.3-1.8 x faster than OpenBLAS's matrix product of so few
    rows at N_x 200-400.
    """
    if by_row:
        for r in range(len(drive)):
            np.dot(v_drive[r], M_drive, out=drive[r])
    else:
        np.dot(v_drive, M_drive, out=drive)
    drive += u_drive
    np.tanh(drive, out=drive)
    if keep:
        x *= keep
        drive *= leak
        x += drive
    else:
        x[...] = drive


@dataclass(frozen=True)
class _RunLayout:
    """A free run's matrices in physical units, and where each part of its state lies.

    The run keeps one row vector ``v`` per row that holds the reservoir state
    ``x``, the physics prediction ``p`` and, for the feedback variants, the
    fed-back measured states ``y``, all in the units they are stepped in.  The
    scalings ``z = (s - o) / c`` are folded into the matrices and constant
    terms (:math:`W^p z(p) = (W^p / c) p - W^p o / c`, and the backbone's
    :math:`C z(p)` returns as :math:`C p` in physical units), so one step is
    the physics, one product for the drive of ``x`` and one for the readout:
    the same equations as the module's, to rounding.  The blocks are ordered
    so that both products read one contiguous slice of ``v``: the drive's
    blocks that the readout does not read, then those both read (``x``, and
    ``p`` when it drives the reservoir and is the backbone), then the
    readout's own.
    """

    n_x: int
    width: int
    x: slice
    p: slice
    fed: object
    drive: slice
    read: slice
    M_drive: np.ndarray
    drive_offset: np.ndarray
    W_read: np.ndarray
    read_offset: np.ndarray
    W_rest: object
    out_scale: np.ndarray
    readout_input: bool
    fit_intercept: bool
    per_row: bool
    every: bool
    keep: float
    leak: float

    @classmethod
    def of(cls, net, W_out):
        res = net.reservoir
        n_x, n_s = res.n_units, len(net.s_scale)
        obs = net.observed
        o_sc, o_off = net.s_scale[obs], net.s_offset[obs]
        per_row = W_out.ndim == 3
        W_x = W_out[..., :n_x] * o_sc[:, None]
        n_z = n_s if net.backbone else 0
        W_rest = W_out[..., n_x + n_z:]
        # blocks: (name, width, drive weights (width, N_x) or None, readout
        # weights (..., n_obs, width) or None)
        blocks = {"x": (n_x, res.W.T, W_x)}
        drive_offset = res.W_b.copy()
        if net.feedback:
            blocks["fed"] = (len(obs), (res.W_fb / o_sc).T, None)
            drive_offset = drive_offset - res.W_fb @ (o_off / o_sc)
        W_pd = None
        if net.physics_drives_reservoir:
            W_pd = (net.W_p / net.s_scale).T
            drive_offset = drive_offset - net.W_p @ (net.s_offset / net.s_scale)
        W_pr = None
        read_offset = o_off * np.ones(W_out.shape[:-1])
        if net.backbone:
            W_z = W_out[..., n_x:n_x + n_s]
            W_pr = W_z * (o_sc[:, None] / net.s_scale)
            W_pr[..., np.arange(len(obs)), obs] += 1.0
            read_offset = -o_sc * (W_z @ (net.s_offset / net.s_scale))
        blocks["p"] = (n_s, W_pd, W_pr)
        only_drive = [b for b, (_, d, r) in blocks.items() if d is not None and r is None]
        both = [b for b, (_, d, r) in blocks.items() if d is not None and r is not None]
        only_read = [b for b, (_, d, r) in blocks.items() if d is None and r is not None]
        order = only_drive + both + only_read
        at, slots = 0, {}
        for b in order:
            slots[b] = slice(at, at + blocks[b][0])
            at += blocks[b][0]
        drive_blocks, read_blocks = only_drive + both, both + only_read
        M_drive = np.ascontiguousarray(np.vstack([blocks[b][1] for b in drive_blocks]))
        W_read = np.concatenate([blocks[b][2] for b in read_blocks], axis=-1)
        return cls(
            n_x=n_x, width=at, x=slots["x"], p=slots["p"], fed=slots.get("fed"),
            drive=slice(0, slots[drive_blocks[-1]].stop),
            read=slice(slots[read_blocks[0]].start, at),
            M_drive=M_drive, drive_offset=drive_offset,
            W_read=np.ascontiguousarray(W_read),
            read_offset=read_offset, W_rest=W_rest if W_rest.shape[-1] else None,
            out_scale=o_sc, readout_input=net.readout_input,
            fit_intercept=net.fit_intercept, per_row=per_row,
            every=bool(np.array_equal(obs, np.arange(n_s))),
            keep=1.0 - res.leak_rate, leak=res.leak_rate)

    def output_offset(self, U_s):
        """The readout's state-independent part at each step, physical units.

        Shape (n_steps, n_rows or 1, n_observed): the scalings' offsets, and
        the scaled input and intercept terms where the readout has them.
        """
        off = self.read_offset
        if self.W_rest is None:
            rows = off.shape if off.ndim == 2 else (1,) + off.shape
            return np.broadcast_to(off, (U_s.shape[0],) + rows)
        feats = readout_features(np.zeros(U_s.shape[:-1] + (0,)), U_s, self.readout_input,
                                 self.fit_intercept)
        rest = (np.einsum("rof,trf->tro", self.W_rest, feats) if self.per_row
                else feats @ self.W_rest.T)
        return rest * self.out_scale + off
