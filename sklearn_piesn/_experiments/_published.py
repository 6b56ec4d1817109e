"""The dissertation's published numbers (Mochiutti 2023, chapter 5).

Keys are ``(table, condition, model, region)``, as in the summary rows; MSE in
the plants' physical units (ESP: min-max scaled outputs), as printed.
"""

PUBLISHED = {}


def _put(table, condition, model, colloc, test):
    PUBLISHED[(table, condition, model, "colloc")] = colloc
    PUBLISHED[(table, condition, model, "test")] = test


# sec. 5.1.1, fig. 23: unforced Van der Pol, one run
_put("fig. 23", "Nx=50", "ESN", 0.3575, 2.0209)
_put("fig. 23", "Nx=50", "PI-ESN", 0.0054, 0.0673)
# sec. 5.1.2.2, fig. 29: forced Van der Pol, one run
_put("fig. 29", "Nx=200", "ESN", 0.1204, 0.8601)
_put("fig. 29", "Nx=200", "PI-ESN-a", 0.0101, 0.1741)
# sec. 5.1.2.3, table 3: forced Van der Pol, mean of 5 runs
_put("table 3", "Nx=100", "ESN", 1.5217, 1.5485)
_put("table 3", "Nx=100", "PI-ESN", 0.1967, 0.2575)
_put("table 3", "Nx=100", "PI-ESN-a", 0.1161, 0.1912)
# sec. 5.1.2.4, table 4: forced Van der Pol against N_x (22 of 120 runs excluded)
for _nx, _v in {100: (1.255, 0.346, 1.758, 0.435), 200: (0.873, 0.400, 1.230, 0.481),
                300: (0.514, 0.274, 0.815, 0.346), 400: (1.373, 0.450, 1.762, 0.614)}.items():
    _put("table 4", f"Nx={_nx}", "ESN", _v[0], _v[2])
    _put("table 4", f"Nx={_nx}", "PI-ESN-a", _v[1], _v[3])
# sec. 5.2.3, table 6: four-tank against N_x (6 of 60 runs excluded)
for _nx, _v in {200: (0.415, 0.032, 0.504, 0.057), 400: (0.289, 0.028, 0.510, 0.044),
                800: (0.366, 0.101, 0.465, 0.094)}.items():
    _put("table 6", f"Nx={_nx}", "ESN", _v[0], _v[2])
    _put("table 6", f"Nx={_nx}", "PI-ESN-a", _v[1], _v[3])
# sec. 5.2.2, fig. 35: four-tank, one run
_put("fig. 35", "Nx=400", "ESN", 0.0468, 0.1266)
_put("fig. 35", "Nx=400", "PI-ESN-a", 0.0016, 0.0221)
# sec. 5.3.2, fig. 41: ESP, one run (min-max scaled outputs)
_put("fig. 41", "Nx=300", "ESN", 0.0026, 0.0084)
_put("fig. 41", "Nx=300", "PI-ESN-a", 0.0004, 0.0011)
# sec. 5.3.2: execution time over the ESP data set (one scenario), PI-ESN 3.9 s against
# Gekko 98.5 s (mean of 10 runs, i7-9750H)
PUBLISHED[("runtime", "1 scenario", "PI-ESN-a free run", "seconds")] = 3.9
PUBLISHED[("runtime", "1 scenario", "Gekko", "seconds")] = 98.5
PUBLISHED[("runtime", "1 scenario", "Gekko", "speed-up")] = 98.5 / 3.9

#: The unit of each published table's numbers (MSE, except the runtime's seconds).
PUBLISHED_UNITS = {
    "fig. 23": "dimensionless", "fig. 29": "dimensionless", "table 3": "dimensionless",
    "table 4": "dimensionless", "fig. 35": "cm^2", "table 6": "cm^2",
    "fig. 41": "min-max scaled", "runtime": "s",
}

#: Runs the dissertation excluded as unstable, and how many it ran.
PUBLISHED_EXCLUDED = {"table 4": (22, 120), "table 6": (6, 60)}

#: The reductions table 6 prints beside its MSEs, in percent (as reductions:
#: the text's "(-92%)" is 92 here), by ``(condition, region)``.
PRINTED_REDUCTIONS = {
    ("table 6", "Nx=200", "colloc"): 92, ("table 6", "Nx=200", "test"): 87,
    ("table 6", "Nx=400", "colloc"): 90, ("table 6", "Nx=400", "test"): 91,
    ("table 6", "Nx=800", "colloc"): 72, ("table 6", "Nx=800", "test"): 80,
}

#: Printed reductions that the printed MSEs beside them do not give (the text's own
#: slips), with the reduction the MSEs give; kept so that the check stays honest.
KNOWN_MISPRINTS = {
    ("table 6", "Nx=200", "test"): "printed (-87%), but 0.504 -> 0.057 is a reduction of 88.7%",
}

#: Final adaptive weights ``(s_d, s_f)`` of the published PI-ESN-a trainings and
#: the share of the data loss in the total weight that the text derives from
#: them, ``e^{-s_d} / (e^{-s_d} + e^{-s_f})`` in percent (figs. 28, 34, 40).
PRINTED_WEIGHTS = {
    "fig. 28": ((-13.75, -13.61), 53.5),
    "fig. 34": ((-14.97, -14.07), 71.1),
    "fig. 40": ((-15.67, 15.66), 99.9),
}
