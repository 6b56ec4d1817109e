"""The held-out stretches the rule scores its candidates on: blocked folds.

The held-out end of each sequence (:func:`~sklearn_piesn.training._hybrid_fit.split_record`)
is the first fold; the blocks of the same length before it, back to where
too little history is left before a block to warm a reservoir up, are the
others.  Each fold's candidates are fitted on the record without its blocks
and free-run over each block from the measured history before it; a
candidate's held-out error is its mean over every block of every fold.

Why more than the end: the end of a record is a fifth of it, and holds two or
three of its input levels.  With noisy measurements every candidate's error
over it is mostly the noise, and the standard error of the one-standard-error
rule with it, so that a correction the test would have rewarded stayed within
one standard error of the physics it corrects.  Four folds hold out four
fifths of the record, every operating point but the first block's, and halve
the standard error for the same noise (blocked cross-validation, sound for
time series whose models forget the far past, as a reservoir's fading memory
does: Bergmeir and Benitez, Information Sciences 191, 192-213, 2012).
"""

from dataclasses import dataclass

from ._rule import MIN_HELD_OUT

__all__ = ["Fold", "blocked_folds", "N_FOLDS"]

#: At most this many folds: the held-out ends and the blocks before them.
N_FOLDS = 4


@dataclass(frozen=True)
class Fold:
    """One block held out of some of the sequences.

    Attributes
    ----------
    blocks : tuple of (int, int, int)
        ``(sequence, start, stop)``: the rows ``start:stop`` of the sequence
        are held out; at most one block per sequence.
    min_piece : int
        Fewest rows a part of a sequence after a block needs to train on (the
        washout and :data:`~sklearn_piesn.training._rule.MIN_HELD_OUT` more).

    Examples
    --------
    >>> from sklearn_piesn.training._folds import Fold
    >>> fold = Fold(((0, 200, 300),), min_piece=70)
    >>> fold.pieces([500])
    [(0, 0, 200), (0, 300, 500)]
    """

    blocks: tuple
    min_piece: int

    def pieces(self, lengths):
        """The rows the fold trains on: ``(sequence, start, stop)`` for each part."""
        held = {i: (a, b) for i, a, b in self.blocks}
        out = []
        for i, n in enumerate(lengths):
            a, b = held.get(i, (n, n))
            out.append((i, 0, a))
            if n - b > self.min_piece:
                out.append((i, b, n))
        return out

    def held_out(self, U_seq, Y_seq, S_seq):
        """Each block with the history before it: ``(U_hist, S_hist, U_held, Y_held)``.

        ``S_seq`` holds every state along each sequence, at least up to its
        block.
        """
        return [(U_seq[i][:a], S_seq[i][:a], U_seq[i][a:b], Y_seq[i][a:b])
                for i, a, b in self.blocks]

    def training(self, lengths, *seqs):
        """The training parts of each of ``seqs`` (lists over the sequences)."""
        parts = self.pieces(lengths)
        return [[s[i][a:b] for i, a, b in parts] for s in seqs]


def blocked_folds(head, lengths, washout, n_folds=N_FOLDS):
    """The folds: the held-out ends, then blocks of their length before them.

    Parameters
    ----------
    head : list of int
        Rows of each sequence before its held-out end (its length where none).
    lengths : list of int
    washout : int
    n_folds : int, default=N_FOLDS
        At most this many folds; fewer where the history before a block would
        be shorter than ``washout + MIN_HELD_OUT`` rows.

    Returns
    -------
    list of Fold
        The first holds the ends (the stretch the probes start from).

    Examples
    --------
    >>> from sklearn_piesn.training._folds import blocked_folds
    >>> [f.blocks for f in blocked_folds([400], [500], washout=50)]
    [((0, 400, 500),), ((0, 300, 400),), ((0, 200, 300),), ((0, 100, 200),)]
    """
    min_piece = washout + MIN_HELD_OUT
    folds = []
    for j in range(n_folds):
        blocks = []
        for i, (h, n) in enumerate(zip(head, lengths)):
            held = n - h
            a = h - j * held
            if held > 0 and a >= min_piece:
                blocks.append((i, a, a + held))
        if not blocks:
            break
        folds.append(Fold(tuple(blocks), min_piece))
    return folds
