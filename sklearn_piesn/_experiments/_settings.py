"""Names and network settings that several experiments share.

A module of constants only, imported by the experiments and the tables, so
that none of them imports another for a constant.
"""

from ..exceptions import (IdentifiabilityWarning, ModelChoiceWarning, OutputRangeWarning,
                          PhysicsMismatchWarning, PhysicsNotUsedWarning)

__all__ = ["PHYSICS_ALONE", "FOUR_TANK_ESN", "ESP_ESN", "RECORDED_WARNINGS", "COUNTED_WARNINGS"]

#: The row of the plant model alone, stepped from the last measured state.
PHYSICS_ALONE = "physics alone"

#: The dissertation's four-tank and ESP networks (sec. 5.2.1, 5.3.1).
FOUR_TANK_ESN = dict(n_reservoir=400, spectral_radius=0.8, leak_rate=1.0, input_scaling=0.1,
                     feedback_scaling=0.2, bias_scaling=0.0, ridge=1e-5)
ESP_ESN = dict(n_reservoir=300, spectral_radius=0.8, leak_rate=0.15, input_scaling=0.1,
               feedback_scaling=0.1, bias_scaling=0.1, ridge=0.0599)

#: The estimators' warnings recorded with each run instead of printed once per run
#: among the tables: ``runs.csv`` column -> warning class.
RECORDED_WARNINGS = {
    "left_output_range": OutputRangeWarning,
    "physics_not_used": PhysicsNotUsedWarning,
    "physics_mismatch": PhysicsMismatchWarning,
    "hybrid_not_chosen": ModelChoiceWarning,
}

#: The ``runs.csv`` columns of warnings that the notes count: the recorded ones
#: and the grey-box studies' ``unidentified``.
COUNTED_WARNINGS = {**RECORDED_WARNINGS, "unidentified": IdentifiabilityWarning}
