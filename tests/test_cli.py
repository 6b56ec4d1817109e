"""The command line: arguments, errors, a tiny run producing its files."""

import os
import subprocess
import sys

import pytest

from sklearn_piesn.__main__ import main
from sklearn_piesn._cli import build_parser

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


def test_help_and_list(capsys):
    assert main(["reproduce", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--quick" in out and "mu-robustness" in out and "--profile" not in out
    assert main(["list"]) == 0
    assert "four-tank" in capsys.readouterr().out


def test_tiny_run_prints_table_and_writes_files(tmp_path, capsys):
    out_dir = tmp_path / "res"
    code = main(["reproduce", "vdp-unforced", "--profile", "tiny", "--output", str(out_dir),
                 "--no-progress", "--seed", "1"])
    assert code == 0
    out = capsys.readouterr().out
    assert "measured mean" in out and "published" in out and "excluded runs: 0" in out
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
    assert "fig. 35" in proc.stdout


@pytest.mark.slow
def test_all_quick(tmp_path):
    assert main(["reproduce", "all", "--quick", "--output", str(tmp_path), "--no-progress"]) == 0
    assert (tmp_path / "summary.csv").exists()
    assert (tmp_path / "esp" / "fig41_prediction.png").exists()
