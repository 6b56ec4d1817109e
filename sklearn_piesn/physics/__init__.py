"""The physics stage: the plant's equations stepped, solved and estimated.

Private subpackage.  Its modules take the user's residual and plain arrays
and return plain arrays or dataclasses; nothing here knows about the
estimators.

- :mod:`~sklearn_piesn.physics._step`: one step of the physics from a batch of
  states, the building block of the hybrid models' free runs;
- :mod:`~sklearn_piesn.physics._compiled`: that step, where explicit, traced
  by CasADi and checked against numpy, for the few rows of a free run (and
  the controller export's physics function);
- :mod:`~sklearn_piesn.physics._inputs`: the residual's validation, shared by
  the physics-informed estimators;
- :mod:`~sklearn_piesn.physics._shooting`: the multiple-shooting problem that
  the parameter estimate (:mod:`sklearn_piesn._estimation`) solves.
"""
