"""The plants and scenarios of the grey-box studies (``mismatch``, ``hidden-states``).

The "true" plants of scenario (c) extend the built-in ones by one term,
written once in their ``rhs`` (numpy, torch and CasADi alike), so the data
and the studies' own baselines come from the same equations.
"""

import numpy as np

from ..datasets import make_esp, make_four_tank, make_van_der_pol
from ..systems import ElectricSubmersiblePump, FourTank, VanDerPol, namespace

__all__ = ["FourTankWithLeaks", "VanDerPolWithFriction", "ESPWithChokeOffset",
           "MISMATCH_PLANTS", "SCENARIOS", "PLANT_TITLES"]


class FourTankWithLeaks(FourTank):
    """The four-tank with a linear leak from the two lower tanks (``-leak h``, 1/s)."""

    def __init__(self, leak=0.003):
        super().__init__()
        self.leak = leak

    def rhs(self, y, u):
        xp = namespace(y, u)
        y, u = xp.cast(y, u)
        zero = 0.0 * y[..., 0]
        return super().rhs(y, u) - xp.stack([self.leak * y[..., 0], self.leak * y[..., 1],
                                             zero, zero])


class VanDerPolWithFriction(VanDerPol):
    """Forced Van der Pol with an extra linear friction ``-friction h2``."""

    def __init__(self, mu=1.0, friction=0.3):
        super().__init__(mu=mu)
        self.friction = friction

    def rhs(self, y, u):
        xp = namespace(y, u)
        y, u = xp.cast(y, u)
        return super().rhs(y, u) - xp.stack([0.0 * y[..., 1], self.friction * y[..., 1]])


class ESPWithChokeOffset(ElectricSubmersiblePump):
    """The ESP whose choke passes more than its opening says: ``z + choke_offset``."""

    def __init__(self, choke_offset=0.08):
        super().__init__()
        self.choke_offset = choke_offset

    def _algebraic(self, p_bh, p_wh, q, f, z):
        return super()._algebraic(p_bh, p_wh, q, f, z + self.choke_offset)


#: Per plant: data set, ESN settings (the dissertation's), the parameters
#: made wrong in scenario (b) and estimated, the true plant of scenario (c)
#: and what is estimated there, the measured states of the hidden-state
#: study, and the MSE's scaling (None: physical units).
MISMATCH_PLANTS = {
    "four-tank": dict(
        make=make_four_tank, sizes=dict(n_train=800, n_val=0, n_colloc=2000, n_test=2000),
        esn=dict(n_reservoir=400, spectral_radius=0.8, leak_rate=1.0, input_scaling=0.1,
                 feedback_scaling=0.2, bias_scaling=0.0, ridge=1e-5, washout=50),
        plant=FourTank, wrong=dict(a1=1.15, a2=1.2, k1=0.9, k2=0.85),
        missing=lambda: FourTankWithLeaks(), missing_estimate=("a1", "a2"),
        observed=("h1", "h2"), scaled=False),
    "vdp-forced": dict(
        make=lambda **kw: make_van_der_pol(forced=True, **kw),
        sizes=dict(n_train=800, n_val=0, n_colloc=2000, n_test=3000),
        esn=dict(n_reservoir=200, spectral_radius=0.8, leak_rate=1.0, input_scaling=0.1,
                 feedback_scaling=1.0, bias_scaling=0.0, ridge=1e-4, washout=50),
        plant=VanDerPol, wrong=dict(mu=1.3),
        missing=lambda: VanDerPolWithFriction(), missing_estimate=("mu",),
        observed=("h1",), scaled=False),
    "esp": dict(
        make=make_esp, sizes=dict(n_train=6000, n_val=0, n_colloc=2000, n_test=4000),
        esn=dict(n_reservoir=300, spectral_radius=0.8, leak_rate=0.15, input_scaling=0.1,
                 feedback_scaling=0.1, bias_scaling=0.1, ridge=0.0599, washout=50),
        plant=ElectricSubmersiblePump, wrong=dict(PI=1.25, M=0.75),
        missing=lambda: ESPWithChokeOffset(), missing_estimate=("C_c", "PI"),
        observed=("p_bh", "p_wh"), scaled=True),
}

#: The unit of each plant's test MSE.
_UNITS = {"four-tank": "cm^2", "vdp-forced": "dimensionless", "esp": "min-max scaled"}
#: How the figures name each plant (the table keys are command-line spellings).
PLANT_TITLES = {"four-tank": "Four-tank", "vdp-forced": "Forced Van der Pol",
                "esp": "Electric submersible pump (ESP)"}

#: Scenario name -> (wrong parameters, missing term, noise).
SCENARIOS = {
    "(a) exact": (False, False, 0.0),
    "(b) parameters off": (True, False, 0.0),
    "(c) term missing": (False, True, 0.0),
    "(c) term missing, noise 1%": (False, True, 0.01),
    "(c) term missing, noise 5%": (False, True, 0.05),
    "(d) params off, noise 1%": (True, False, 0.01),
    "(d) params off, noise 5%": (True, False, 0.05),
}


def _scale_of(Y_train, scaled):
    if not scaled:
        return None
    lo, hi = Y_train.min(axis=0), Y_train.max(axis=0)
    return np.where(hi > lo, hi - lo, 1.0)
