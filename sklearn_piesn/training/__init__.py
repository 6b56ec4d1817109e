"""The training stage: fit pipelines and the rule that picks a model.

Private subpackage.  Its stages take plain data and return dataclasses; the
estimators validate their arguments, call a pipeline and store what it
returns.

- :mod:`~sklearn_piesn.training._hybrid_network`: the hybrid model's fixed
  part and its teacher-forced rows and free runs;
- :mod:`~sklearn_piesn.training._hybrid_fit`: the stages of a hybrid fit;
- :mod:`~sklearn_piesn.training._hybrid_readout`: the correction's ridge
  regression over the teacher-forced rows;
- :mod:`~sklearn_piesn.training._rule`: the one rule that picks the model on
  held-out data.
"""
