"""The code the README and the docs show: the same snippet, history = training data, and it runs."""

import ast
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _markdown_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def _rst_blocks(path):
    blocks, lines = [], path.read_text().splitlines()
    for i, line in enumerate(lines):
        if line.strip() == ".. code-block:: python":
            body = []
            for nxt in lines[i + 1:]:
                if nxt.strip() and not nxt.startswith(" "):
                    break
                body.append(nxt)
            indent = min(len(x) - len(x.lstrip()) for x in body if x.strip())
            blocks.append("\n".join(x[indent:] for x in body).strip() + "\n")
    return blocks


SNIPPETS = {
    "README.md": _markdown_blocks(ROOT / "README.md"),
    "docs/index.rst": _rst_blocks(ROOT / "docs" / "index.rst"),
    "docs/install.rst": _rst_blocks(ROOT / "docs" / "install.rst"),
}


def test_every_page_has_its_snippet():
    assert all(len(blocks) == 1 for blocks in SNIPPETS.values()), {
        k: len(v) for k, v in SNIPPETS.items()}


def test_readme_and_index_show_the_same_code():
    def code(src):  # the same statements, whatever the comments and layout
        return ast.dump(ast.parse(src))

    assert code(SNIPPETS["README.md"][0]) == code(SNIPPETS["docs/index.rst"][0])


def _calls(tree, attr):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and isinstance(n.func, ast.Attribute) and n.func.attr == attr]


@pytest.mark.parametrize("page", list(SNIPPETS))
def test_the_free_run_continues_from_the_training_data_only(page):
    # the measured history passed to predict must be what fit was trained on:
    # anything longer feeds in the collocation outputs the method never sees
    tree = ast.parse(SNIPPETS[page][0])
    fits = {(ast.dump(c.args[0]), ast.dump(c.args[1])) for c in _calls(tree, "fit")}
    predicts = _calls(tree, "predict")
    assert fits and predicts
    for call in predicts:
        history = {k.arg: ast.dump(k.value) for k in call.keywords}
        assert (history["U_past"], history["Y_past"]) in fits, ast.unparse(call)


@pytest.mark.slow
@pytest.mark.parametrize("page", ["README.md", "docs/install.rst"])
def test_the_snippet_runs(page):
    namespace = {}
    exec(compile(SNIPPETS[page][0], page, "exec"), namespace)  # noqa: S102
    assert namespace["Y_hat"].shape == namespace["data"].Y[800:].shape


@pytest.mark.parametrize("module", ["sklearn_piesn", "sklearn_piesn.systems",
                                    "sklearn_piesn.datasets", "sklearn_piesn.model_selection",
                                    "sklearn_piesn.plotting", "sklearn_piesn.exceptions",
                                    "sklearn_piesn.control"])
def test_every_public_name_has_its_api_entry(module):
    import importlib
    import inspect

    api = (ROOT / "docs" / "api.rst").read_text()
    sections = re.split(r"\.\. currentmodule:: ", api)
    listed = {s.split("\n", 1)[0].strip(): set(re.findall(r"^   (\w+)$", s, flags=re.M))
              for s in sections[1:]}
    documented = {id(getattr(importlib.import_module(m), n)) for m, names in listed.items()
                  for n in names}
    mod = importlib.import_module(module)
    missing = [n for n in mod.__all__ if (inspect.isclass(getattr(mod, n))
                                          or inspect.isfunction(getattr(mod, n)))
               and id(getattr(mod, n)) not in documented]
    assert not missing, f"docs/api.rst lacks {missing} (public in {module})"


def test_the_cli_page_lists_every_registered_experiment():
    from sklearn_piesn._experiments import EXPERIMENTS

    page = (ROOT / "docs" / "cli.rst").read_text()
    listed = re.findall(r"^``([\w-]+)``  ", page, flags=re.M)  # the table's first column
    assert listed == [*EXPERIMENTS, "all"]


def test_every_entry_of_the_index_where_to_go_next_is_a_link():
    page = (ROOT / "docs" / "index.rst").read_text()
    entries = re.split(r"\n- ", page.split("Where to go next:", 1)[1].split("\n\n.. ")[0])[1:]
    assert len(entries) >= 5
    for entry in entries:
        assert entry.startswith((":doc:", ":ref:")), entry
    assert any(e.startswith(":doc:`the example gallery <auto_examples/index>`")
               for e in entries)


def test_the_readme_points_a_new_plant_to_its_residual_page():
    readme = (ROOT / "README.md").read_text()
    links = dict((text, target) for text, target in re.findall(r"\[([^]]+)\]\(([^)]+)\)",
                                                               readme))
    target = links.get("A residual for your own plant")
    assert target == "docs/user_guide/residuals.rst" and (ROOT / target).is_file()
    title = (ROOT / target).read_text().splitlines()[0]
    assert title == "A residual for your own plant"
    example = links.get("Writing the residual of your own plant")
    assert example and (ROOT / example).is_file()
    # before the feature list, next to the usage a newcomer reads first
    assert readme.index(target) < readme.index("- `ESNRegressor`")


def test_the_hybrid_pages_example_and_its_exports_run_as_written():
    # the user guide's hybrid page: a leak the equations lack, corrected by
    # the network, then the same model exported to torch and CasADi
    pytest.importorskip("casadi")
    using, _, loop = _rst_blocks(ROOT / "docs" / "user_guide" / "hybrid.rst")
    ns = {}
    exec(compile(using, "hybrid.rst", "exec"), ns)  # noqa: S102
    mse = {k: float(((ns[k] - ns["Y_new"]) ** 2).mean()) for k in ("Y_hat", "Y_phys", "Y_net")}
    # the page says 1.6e-26 for the error term, 0.0015 for the hybrid, 0.093 alone
    assert mse["Y_hat"] < 1e-20 and mse["Y_net"] < 0.03 * mse["Y_phys"], mse
    assert ns["est"].model_choice_.winner.label == "physics (linear error term)"
    assert ns["hyb"].model_choice_.winner.label == "full hybrid (ridge 1e-05)"
    p = ns["est"].error_term_params_
    assert abs(p["error_h1_h1"].value + 0.0015) < 1e-9 and abs(p["error_h2_h2"].value + 0.0015) < 1e-9
    assert abs(ns["est"].error_term_residual_.parameter_values()["a1"] - 0.071) < 1e-9
    parts = ns["parts"]
    assert abs(parts.physics + parts.correction - ns["Y_net"]).max() < 1e-12
    exec(compile(loop, "hybrid.rst", "exec"), ns)  # noqa: S102
    ref = ns["Y_hat"][:300]
    # the page says 1e-13 (2.8e-14 measured): the same arithmetic, in another order
    assert abs(ns["Y_torch"].detach().numpy() - ref).max() < 1e-11
    assert abs(np.array(ns["Y_casadi"]) - ref).max() < 1e-11


def test_the_hybrid_pages_sensor_example_runs_as_written():
    # "Sensors that saturate": the level above the sensor's top is the rig's,
    # the prediction is what the sensor reads, and both beat the physics alone
    block = _rst_blocks(ROOT / "docs" / "user_guide" / "hybrid.rst")[1]
    assert "sensor_range=(None, 12.0)" in block
    ns = {}
    exec(compile(block, "hybrid.rst", "exec"), ns)  # noqa: S102
    Y_new = ns["Y"][900:]
    est, history = ns["est"], ns["history"]
    mse = float(((ns["Y_hat"] - Y_new) ** 2).mean())
    physics = float(((est.predict_physics(ns["U_new"], **history) - Y_new) ** 2).mean())
    assert mse < 0.05 * physics, (mse, physics)          # the page: 0.00102 against 0.146
    assert ns["Y_hat"].max() <= 12.0
    assert abs(ns["levels"].max() - ns["H"][900:].max()) < 0.2   # 16.4 both
