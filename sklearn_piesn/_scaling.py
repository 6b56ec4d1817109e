"""Affine scaling of inputs and outputs inside the estimators (dissertation eq. 28)."""

import numpy as np


class AffineScaler:
    """A fitted affine map ``z = (v - offset) / scale`` applied column-wise.

    ``method="minmax"`` is the dissertation's eq. 28,
    ``z = (v - v_min) / (v_max - v_min)``, fitted on the training data;
    ``"standard"`` centres on the mean and divides by the standard deviation;
    ``None`` is the identity.  Constant columns get ``scale = 1`` so that they
    map to zero instead of dividing by zero.

    The map is kept as two plain arrays so that the physics loss can apply it to
    torch tensors without importing this class.
    """

    def __init__(self, method="minmax"):
        self.method = method

    def fit(self, V):
        V = np.asarray(V, dtype=float)
        n = V.shape[1]
        if self.method == "minmax":
            lo, hi = V.min(axis=0), V.max(axis=0)
            offset, scale = lo, hi - lo
        elif self.method == "standard":
            offset, scale = V.mean(axis=0), V.std(axis=0)
        elif self.method is None:
            offset, scale = np.zeros(n), np.ones(n)
        else:  # pragma: no cover - guarded by parameter validation
            raise ValueError(f"Unknown scaling {self.method!r}.")
        scale = np.where(scale > np.finfo(float).eps * (1 + np.abs(offset)), scale, 1.0)
        self.offset_ = offset
        self.scale_ = scale
        return self

    def transform(self, V):
        return (V - self.offset_) / self.scale_

    def inverse_transform(self, Z):
        return Z * self.scale_ + self.offset_
