"""Input signals and the data sets of the dissertation's experiments.

- :func:`aprbs`: amplitude-modulated pseudo-random binary sequence inputs;
- :func:`make_van_der_pol`, :func:`make_four_tank`, :func:`make_esp`: the
  simulated plants of chapter 5, split in time into train, validation,
  collocation and test regions;
- :func:`operating_envelope`: a plant's approximate output range over a box of
  constant inputs, prior knowledge for the estimators' ``output_range``.
"""

from ._aprbs import aprbs
from ._plants import make_esp, make_four_tank, make_van_der_pol, operating_envelope

__all__ = ["aprbs", "make_van_der_pol", "make_four_tank", "make_esp", "operating_envelope"]
