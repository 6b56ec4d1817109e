"""A one-state tank the tests write as a user would (``Plant`` with ``namespace``)."""

import numpy as np

from sklearn_piesn.systems import Plant, namespace

DT = 2.0  # s: the tank's sampling time


class Tank(Plant):
    """A tank filled by a pump and drained through an outlet, with a leak ``leak h``."""

    state_names, state_units = ("h",), ("cm",)
    input_names, input_units = ("pump",), ("V",)
    state_bounds = np.array([[0.0], [40.0]])
    input_bounds = np.array([[0.5], [5.0]])
    default_dt = DT

    def __init__(self, A=30.0, k=3.0, a=0.07, leak=0.0, g=981.0):
        self.A, self.k, self.a, self.leak, self.g = A, k, a, leak, g

    def rhs(self, y, u):
        xp = namespace(y, u)
        h = xp.relu(y[..., 0])
        return xp.stack([(self.k * u[..., 0] - self.a * xp.sqrt(2 * self.g * h + 1e-9)
                          - self.leak * h) / self.A])

    def project(self, y):
        return namespace(y).relu(y)
