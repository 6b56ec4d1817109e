"""Which published numbers an experiment reproduced, with a stated tolerance.

Every summary row that carries a published number is one *check*: its
measured mean against the dissertation's value.  A check is

- ``reproduced`` when the measured value is within a factor
  :data:`VALUE_FACTOR` of the published one (MSE, speed-up) or, for the
  error reduction against the ESN, within :data:`REDUCTION_POINTS`
  percentage points;
- ``better`` or ``worse`` when it lies outside that band (a smaller MSE, a
  larger speed-up or a larger reduction is better);
- ``not measured`` when every run of the row was excluded, or the
  measurement was not made (Gekko not installed).

Wall times in seconds are not checked: the dissertation's machine is not
this one; their ratio (the speed-up) is.
"""

import math
import textwrap
from dataclasses import dataclass

from ._settings import PHYSICS_ALONE

#: A measured MSE or speed-up within this factor of the published one counts as reproduced.
VALUE_FACTOR = 2.0
#: A measured reduction within this many percentage points of the published one counts.
REDUCTION_POINTS = 10.0
#: Quantities whose published values are checked, and whether larger is better.
CHECKED = {"MSE": False, "speed-up": True}
OUTCOMES = ("reproduced", "better", "worse", "not measured")
#: Test MSEs below this fraction of the ESN's are both exact to rounding: a tie.
EXACT_FRACTION = 1e-20
#: Where the verdict's "worse" counts are explained.
READ_FIRST = ("read docs/results.rst, 'Read this first', before quoting these: the package "
              "reproduces the dissertation's reductions against the ESN on most settings, "
              "its absolute errors on few (on fig. 35, the four-tank, the ESN's and the "
              "default PI-ESN-a's are 6 to 170 times the published ones).")


@dataclass(frozen=True)
class Check:
    """One published number against its measured counterpart.

    Attributes
    ----------
    label : str
        Table, condition, model and region.
    what : str
        ``"MSE"``, ``"speed-up"`` or ``"reduction"``.
    measured, published : float
        The measured mean and the published value (a reduction in percent).
    unit : str
    outcome : str
        One of :data:`OUTCOMES`.
    """

    label: str
    what: str
    measured: float
    published: float
    unit: str
    outcome: str

    def describe(self):
        """Short text: measured against published, and by how much."""
        if self.outcome == "not measured":
            return f"{self.label} {self.what} (published {_num(self.published)}{self._u()})"
        if self.what == "reduction":
            return (f"{self.label} reduction vs ESN {self.measured:.0f}% against "
                    f"{self.published:.0f}% ({self.measured - self.published:+.0f} points)")
        ratio = self.measured / self.published
        factor = f"{ratio:.0f}x" if ratio >= 10 else f"{ratio:.2g}x"
        return (f"{self.label} {self.what} {_num(self.measured)} against "
                f"{_num(self.published)}{self._u()} ({factor} the published)")

    def _u(self):
        return f" {self.unit}" if self.unit and self.unit != "dimensionless" else ""


def _num(x):
    return "0" if x == 0 else f"{x:.3g}"


def _finite(x):
    return isinstance(x, (int, float)) and math.isfinite(x)


def _band(measured, published, larger_is_better):
    ratio = measured / published
    if 1.0 / VALUE_FACTOR <= ratio <= VALUE_FACTOR:
        return "reproduced"
    return "better" if (ratio > VALUE_FACTOR) == larger_is_better else "worse"


def checks(rows):
    """The checks of a list of summary rows.

    Parameters
    ----------
    rows : list of dict
        Summary rows (:func:`~sklearn_piesn._experiments.summarize` and the
        runtime rows).

    Returns
    -------
    list of Check

    Examples
    --------
    >>> from sklearn_piesn._experiments._verdict import checks
    >>> row = dict(table="fig. 35", condition="Nx=400", model="ESN", region="test",
    ...            quantity="MSE", unit="cm^2", mean=8.57, published=0.1266, n_runs=1,
    ...            reduction_pct=float("nan"), published_reduction_pct=float("nan"))
    >>> [c.outcome for c in checks([row])]
    ['worse']
    """
    out = []
    for r in rows:
        quantity = r.get("quantity", "MSE")
        if quantity not in CHECKED:
            continue
        label = " ".join(x for x in (r["table"], r["condition"], r["model"], r["region"]) if x)
        if quantity != "MSE":
            label = " ".join(x for x in (r["table"], r["condition"], r["model"]) if x)
        pub, meas = r.get("published"), r.get("mean")
        measured = r.get("n_runs", 0) > 0 and _finite(meas)
        if _finite(pub):
            outcome = (_band(meas, pub, CHECKED[quantity]) if measured and pub > 0
                       else "not measured")
            out.append(Check(label, quantity, meas, pub, r.get("unit", ""), outcome))
        pub_red, red = r.get("published_reduction_pct"), r.get("reduction_pct")
        if _finite(pub_red):
            if measured and _finite(red):
                diff = red - pub_red
                outcome = ("reproduced" if abs(diff) <= REDUCTION_POINTS
                           else "better" if diff > 0 else "worse")
            else:
                outcome = "not measured"
            out.append(Check(label, "reduction", red, pub_red, "%", outcome))
    return out


def verdict(rows, width=100):
    """The verdict lines of an experiment: a summary line, then the checks by outcome.

    Parameters
    ----------
    rows : list of dict
        Summary rows.
    width : int, default=100
        Wrap the lists of checks at this width.

    Returns
    -------
    list of str
        ``["verdict: ...", "  reproduced: ...", ...]``; one line saying so
        when no published number is comparable.

    Examples
    --------
    >>> from sklearn_piesn._experiments._verdict import verdict
    >>> verdict([])[0]
    'verdict: the dissertation published no number for this table (plots only).'
    """
    cs = checks(rows)
    floor = physics_floor(rows, width)
    if not cs:
        return ["verdict: the dissertation published no number for this table (plots only)."
                ] + floor
    counts = {o: sum(c.outcome == o for c in cs) for o in OUTCOMES}
    head = (f"verdict: {counts['reproduced']} of {len(cs)} published numbers reproduced "
            f"(tolerance: MSE and speed-up within a factor {VALUE_FACTOR:g}, reduction vs "
            f"ESN within {REDUCTION_POINTS:g} percentage points); "
            + ", ".join(f"{counts[o]} {o}" for o in OUTCOMES[1:]) + ".")
    lines = [head]
    if counts["worse"]:
        lines.append(textwrap.fill(READ_FIRST, width, initial_indent="  ",
                                   subsequent_indent="    "))
    for outcome in OUTCOMES:
        items = [c.describe() for c in cs if c.outcome == outcome]
        if items:
            lines.append(textwrap.fill("; ".join(items), width, initial_indent=f"  {outcome}: ",
                                       subsequent_indent="    "))
    return lines + floor


def physics_floor(rows, width=100):
    """Lines comparing the physics alone with the best network on each test region.

    Parameters
    ----------
    rows : list of dict
        The summary rows of one experiment; those of the ``physics alone``
        and of the networks on each test region are compared.
    width : int, default=100
        Line width of the wrapped text.

    Returns
    -------
    list of str
        One (wrapped) line per table and condition that has a ``physics alone`` test
        row, e.g. ``"  physics alone: fig. 35 Nx=400 test MSE 0 against 0.0911
        cm^2 for the best network (PI-ESN-a): the networks do not beat the
        physics they are given."``
    """

    out = []
    tests = {}
    for r in rows:
        if r.get("quantity", "MSE") == "MSE" and r["region"] == "test":
            tests.setdefault((r["table"], r["condition"]), []).append(r)
    for (table, condition), group in tests.items():
        phys = [r for r in group if r["model"] == PHYSICS_ALONE and _finite(r["mean"])]
        nets = [r for r in group if r["model"] != PHYSICS_ALONE and _finite(r["mean"])]
        if not phys or not nets:
            continue
        best = min(nets, key=lambda r: r["mean"])
        unit = phys[0].get("unit", "")
        unit = f" {unit}" if unit and unit != "dimensionless" else ""
        esn = [r["mean"] for r in nets if r["model"] == "ESN"]
        exact = EXACT_FRACTION * (esn[0] if esn else 1.0)
        if max(best["mean"], phys[0]["mean"]) <= exact:
            # the data were made by the physics' own steps: both reproduce them
            # to rounding, and which of two rounding errors is smaller means nothing
            of = "of the ESN's MSE" if esn else "in the table's unit"
            how = f"a tie: both are exact to rounding (below {EXACT_FRACTION:g} {of})."
        elif best["mean"] < phys[0]["mean"]:
            how = "the networks beat the physics they are given."
        else:
            how = "the networks do not beat the physics they are given."
        out.append(textwrap.fill(
            f"physics alone: {table} {condition} test MSE {_num(phys[0]['mean'])} against "
            f"{_num(best['mean'])}{unit} for the best network ({best['model']}): {how}",
            width, initial_indent="  ", subsequent_indent="    "))
    return out
