"""The command line: arguments, errors, a tiny run producing its files, safe output folders."""

import io
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import sklearn_piesn._experiments as experiments
from sklearn_piesn.__main__ import main
from sklearn_piesn._cli import build_parser
from sklearn_piesn._experiments import _output
from sklearn_piesn._experiments._core import progress_bar, run_tasks

pytest.importorskip("matplotlib")


def test_parser_defaults_and_options():
    args = build_parser().parse_args(["reproduce", "vdp-forced"])
    assert (args.experiment, args.output, args.quick, args.n_jobs, args.seed, args.search) == (
        "vdp-forced", None, False, 1, 0, False)
    args = build_parser().parse_args(
        ["reproduce", "esp", "--output", "d", "--quick", "--n-jobs", "2", "--seed", "7",
         "--search"])
    assert (args.output, args.quick, args.n_jobs, args.seed, args.search) == ("d", True, 2, 7, True)


def test_unknown_experiment_is_a_clear_error(capsys):
    assert main(["reproduce", "no-such-experiment"]) == 2
    err = capsys.readouterr().err
    assert "unknown experiment 'no-such-experiment'" in err and "vdp-forced" in err


def test_usage_errors_return_nonzero(capsys):
    assert main([]) == 2
    assert main(["reproduce"]) == 2  # missing EXPERIMENT (argparse)
    assert main(["reproduce", "esp", "--n-jobs", "x"]) == 2
    assert main(["reproduce", "esp", "--n-jobs", "0"]) == 2
    capsys.readouterr()


@pytest.mark.parametrize("n_jobs", ["-5", "-2"])
def test_n_jobs_below_minus_one_is_refused(n_jobs, capsys, monkeypatch):
    monkeypatch.setattr(experiments, "run_experiment", _must_not_run)
    assert main(["reproduce", "esp", "--n-jobs", n_jobs]) == 2
    err = capsys.readouterr().err
    assert "--n-jobs must be a positive number or -1" in err and n_jobs in err


def _must_not_run(*args, **kwargs):
    raise AssertionError("the experiment ran before the arguments were checked")


def _bad_outputs(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("mine")
    return {"a file": str(a_file), "below a file": str(a_file / "sub"),
            "unwritable (/proc)": "/proc/sklearn-piesn-results", "/proc itself": "/proc",
            "a folder of other files": str(foreign)}


@pytest.mark.parametrize("kind", ["a file", "below a file", "unwritable (/proc)", "/proc itself",
                                  "a folder of other files"])
@pytest.mark.parametrize("experiment", ["four-tank", "all"])
def test_bad_output_is_a_one_line_error_before_computing(kind, experiment, tmp_path, capsys,
                                                         monkeypatch):
    if kind.endswith("(/proc)") and not os.path.isdir("/proc"):
        pytest.skip("no /proc on this system")
    path = _bad_outputs(tmp_path)[kind]
    monkeypatch.setattr(experiments, "run_experiment", _must_not_run)
    assert main(["reproduce", experiment, "--output", path, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sklearn-piesn: error: --output ")
    assert "Traceback" not in err
    if kind == "a folder of other files":  # nothing of the user's is touched
        assert os.listdir(path) == ["thesis.tex"]


def test_output_naming_a_file_fails_fast_from_the_shell(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    proc = subprocess.run(
        [sys.executable, "-m", "sklearn_piesn", "reproduce", "four-tank", "--output",
         str(a_file)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"sklearn-piesn: error: --output {a_file} is a file, not a folder: name a new or empty "
        "folder."]
    assert proc.stdout == "" and a_file.read_text() == "x"


def _tiny(experiment, out_dir, *extra):
    return main(["reproduce", experiment, "--profile", "tiny", "--output", str(out_dir),
                 "--no-progress", *extra])


def _hidden(folder):
    return [e for e in os.listdir(folder) if e.startswith(".")]


def test_a_previous_run_is_replaced_whole_and_the_replacement_is_announced(tmp_path, capsys):
    out_dir = tmp_path / "res"
    assert _tiny("vdp-unforced", out_dir) == 0
    first = set(os.listdir(out_dir))
    capsys.readouterr()
    assert _tiny("mu-robustness", out_dir) == 0
    out = capsys.readouterr().out
    assert f"{out_dir} holds a previous run (vdp-unforced" in out
    assert "replacing the previous run: vdp-unforced" in out
    files = set(os.listdir(out_dir))
    # no stale files of the first run (its fig. 23) are mixed into the second
    assert "fig31_mu_robustness.png" in files and "fig23_prediction.png" in first - files
    assert json.loads((out_dir / "results.json").read_text())["experiment"] == "mu-robustness"
    assert _hidden(tmp_path) == []


def _interrupted(experiment, out_dir):
    try:
        return _tiny(experiment, out_dir)
    except KeyboardInterrupt:
        pytest.fail("the interrupt escaped main(), with the folder half written")


def _interrupt_while_saving(monkeypatch):
    from matplotlib.figure import Figure

    def savefig(self, *args, **kwargs):  # the CSVs are written, the PNGs not yet
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", savefig)


def test_interrupt_while_saving_keeps_the_previous_complete_set(tmp_path, capsys, monkeypatch):
    out_dir = tmp_path / "res"
    assert _tiny("vdp-unforced", out_dir) == 0
    before = {f: (out_dir / f).read_bytes() for f in os.listdir(out_dir)}
    capsys.readouterr()
    _interrupt_while_saving(monkeypatch)
    assert _interrupted("mu-robustness", out_dir) == 130
    assert "interrupted" in capsys.readouterr().err
    after = {f: (out_dir / f).read_bytes() for f in os.listdir(out_dir)}
    assert after == before
    assert _hidden(tmp_path) == []


def test_interrupt_while_saving_a_first_run_leaves_no_folder(tmp_path, capsys, monkeypatch):
    _interrupt_while_saving(monkeypatch)
    assert _interrupted("vdp-unforced", tmp_path / "res") == 130
    capsys.readouterr()
    assert os.listdir(tmp_path) == []


def test_sigint_during_the_swap_is_held_until_the_new_set_is_in_place(tmp_path, monkeypatch):
    target = tmp_path / "res"
    target.mkdir()
    (target / "results.json").write_text('{"experiment": "old"}')
    (target / "old.png").write_text("old")
    real_rename = os.rename
    calls = []

    def rename(src, dst):  # a real SIGINT right after the old set is moved aside
        real_rename(src, dst)
        calls.append(dst)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(_output.os, "rename", rename)

    def write(folder):
        with open(os.path.join(folder, "results.json"), "w") as fh:
            fh.write('{"experiment": "new"}')

    with pytest.raises(KeyboardInterrupt):
        _output.replace_folder(str(target), write)
    assert len(calls) == 2 and os.listdir(target) == ["results.json"]
    assert json.loads((target / "results.json").read_text())["experiment"] == "new"
    assert _hidden(tmp_path) == []


def test_a_single_step_draws_no_progress_bar(tmp_path, capsys):
    assert main(["reproduce", "vdp-unforced", "--profile", "tiny", "--output",
                 str(tmp_path / "r")]) == 0  # one reservoir: one step
    err = capsys.readouterr().err
    assert "\r" not in err and "0/1" not in err and "1/1" not in err


def test_progress_in_a_log_is_whole_lines():
    log = io.StringIO()
    bar = progress_bar(25, "four-tank", stream=log)
    for _ in range(25):
        bar.update(1)
    bar.close()
    text = log.getvalue()
    lines = text.splitlines()
    assert "\r" not in text and 2 <= len(lines) <= 11
    assert lines[-1].startswith("four-tank: 25/25 runs done")


def test_help_and_list(capsys):
    assert main(["reproduce", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--quick" in out and "mu-robustness" in out and "--profile" not in out
    assert main(["list"]) == 0
    assert "four-tank" in capsys.readouterr().out


def _reproduce_help(capsys):
    assert main(["reproduce", "--help"]) == 0
    return capsys.readouterr().out


def test_help_lists_every_registered_experiment(capsys):
    out = _reproduce_help(capsys)
    # an item of the list starts its line, unlike the names in the usage text
    listed = re.findall(r"^  (\S+)  ", out.split("experiments:", 1)[1], flags=re.M)
    assert listed == [*experiments.EXPERIMENTS, "all"]
    for name in experiments.STUDY_NAMES:
        assert f"{name}:" in out or f"{name}," in out  # named as a study
    all_line = re.search(r"^  all +(.*)$", out, flags=re.M).group(1)
    assert f"all {len(experiments.EXPERIMENTS)} experiments" in all_line
    assert "of the above" not in out


def test_help_follows_the_registry(capsys, monkeypatch):
    def toy(ctx):
        """A toy experiment registered by a test."""

    monkeypatch.setitem(experiments.EXPERIMENTS, "toy", toy)
    out = _reproduce_help(capsys)
    assert re.search(r"^  toy +A toy experiment registered by a test$", out, flags=re.M)
    assert f"all {len(experiments.EXPERIMENTS)} experiments" in out


def _quiet_env():
    # without PYTHONUNBUFFERED the child's stdout is block-buffered in a pipe, as
    # in a log file: what it prints must be flushed to be seen
    env = dict(os.environ)
    env.pop("PYTHONUNBUFFERED", None)
    return env


def _previous_run(folder, experiment):
    folder.mkdir()
    (folder / "results.json").write_text(json.dumps({"experiment": experiment}))
    return (folder / "results.json").read_bytes()


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _interrupt_after_first_line(cmd, cwd, pause):
    """Start ``cmd``, wait for its first line on stdout, then send Ctrl-C.

    The SIGINT goes to the whole process group, as a terminal's Ctrl-C does,
    so joblib's worker processes receive it too.
    """
    # a shell without job control that starts pytest in the background
    # (``cmd &``, also ``nohup cmd &``) hands it SIGINT ignored; Python then
    # installs no KeyboardInterrupt handler in the child, and the Ctrl-C
    # would be lost
    proc = subprocess.Popen(cmd, cwd=cwd, env=_quiet_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_default_sigint)
    try:
        first = proc.stdout.readline()
        time.sleep(pause)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, first, out, err


def test_ctrl_c_during_a_run_exits_with_130_and_one_line(tmp_path):
    out_dir = tmp_path / "res"
    before = _previous_run(out_dir, "vdp-forced")
    # two reservoirs on two processes: the interrupt reaches joblib's workers too
    rc, first, _, err = _interrupt_after_first_line(
        [sys.executable, "-m", "sklearn_piesn", "reproduce", "vdp-forced", "--profile",
         "tiny", "--n-jobs", "2", "--output", str(out_dir)], tmp_path, pause=1.5)
    assert first.startswith(f"note: {out_dir} holds a previous run")
    assert rc == 130, err
    assert err.splitlines()[-1] == ("sklearn-piesn: interrupted; folders not yet written "
                                    "were left as they were (no partial results).")
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert os.listdir(out_dir) == ["results.json"]
    assert (out_dir / "results.json").read_bytes() == before
    assert _hidden(tmp_path) == []


def _blocked_signals(_):
    with open("/proc/self/status") as f:
        line = next(line for line in f if line.startswith("SigBlk:"))
    return os.getpid(), int(line.split()[1], 16)


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads Linux's /proc")
def test_worker_processes_never_see_ctrl_c():
    # Under load a worker still importing when Ctrl-C reached the process group
    # printed its own traceback after the command's one-line message.
    results = run_tasks(_blocked_signals, list(range(4)), n_jobs=2, progress=False)
    assert {pid for pid, _ in results} - {os.getpid()}, "no worker process ran a task"
    assert all(mask >> (signal.SIGINT - 1) & 1 for _, mask in results)
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())


def test_ctrl_c_inside_a_string_exec_still_exits_with_130(tmp_path):
    # An interrupt that ends a string exec() (dataclasses and namedtuple run
    # them while a module is imported mid-run) made ``python -m`` die by
    # SIGINT (-2) even though the command caught it and returned 130.
    (tmp_path / "interrupted_in_exec.py").write_text(textwrap.dedent("""
        import sys

        import sklearn_piesn._experiments as experiments
        from sklearn_piesn._cli import main

        def run_experiment(name, ctx):
            print("started", flush=True)
            exec("import time; time.sleep(60)")

        experiments.run_experiment = run_experiment
        sys.exit(main(["reproduce", "four-tank", "--output", sys.argv[1], "--no-progress"]))
    """))
    rc, first, out, err = _interrupt_after_first_line(
        [sys.executable, "-m", "interrupted_in_exec", str(tmp_path / "res")], tmp_path,
        pause=0.2)
    assert first == "started\n"
    assert rc == 130, err
    assert err.strip().splitlines() == ["sklearn-piesn: interrupted; folders not yet written "
                                        "were left as they were (no partial results)."]
    assert not (tmp_path / "res").exists()


def test_tiny_run_prints_table_and_writes_files(tmp_path, capsys):
    out_dir = tmp_path / "res"
    code = main(["reproduce", "vdp-unforced", "--profile", "tiny", "--output", str(out_dir),
                 "--no-progress", "--seed", "1"])
    assert code == 0
    out = capsys.readouterr().out
    assert "measured [dimensionless]" in out and "published [dimensionless]" in out
    assert "excluded runs: 0" in out and "verdict:" in out and "physics alone" in out
    files = set(os.listdir(out_dir))
    assert {"summary.csv", "runs.csv", "results.json", "fig23_prediction.png"} <= files


def test_search_flag_runs_a_grid_search(tmp_path, capsys):
    code = main(["reproduce", "vdp-forced", "--profile", "tiny", "--search", "--output",
                 str(tmp_path), "--no-progress"])
    assert code == 0
    out = capsys.readouterr().out
    assert "--search: grid search" in out
    header = (tmp_path / "runs.csv").read_text().splitlines()[0]
    assert "ridge" in header and "input_scaling" in header


def test_default_output_folder_is_in_the_working_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce", "mu-robustness", "--profile", "tiny", "--no-progress"]) == 0
    assert (tmp_path / "piesn-results" / "mu-robustness" / "summary.csv").exists()
    capsys.readouterr()


@pytest.mark.slow
def test_python_dash_m_entry_point(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "sklearn_piesn", "reproduce", "four-tank", "--profile", "tiny",
         "--output", str(tmp_path), "--no-progress"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "fig. 35" in proc.stdout and "MSE [cm^2]" in proc.stdout


@pytest.mark.slow
def test_all_quick(tmp_path):
    assert main(["reproduce", "all", "--quick", "--output", str(tmp_path), "--no-progress"]) == 0
    assert (tmp_path / "summary.csv").exists()
    assert (tmp_path / "esp" / "fig41_prediction.png").exists()
