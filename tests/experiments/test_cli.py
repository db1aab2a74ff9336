"""The ``gepjax`` command in-process: errors name the key, ``run`` refuses
multi-variant configs, and ``report`` rebuilds a results folder."""

import pathlib

import pytest

from gepjax.experiments import cli

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_unknown_key_is_a_clear_error(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", str(ROOT / "configs" / "gepnn-ramp.toml"), "--set", "activaton=ramp"])
    assert "activaton" in str(e.value) and "activation" in str(e.value)


def test_run_refuses_a_sweep_config():
    with pytest.raises(SystemExit) as e:
        cli.main(["run", str(ROOT / "configs" / "table4.toml")])
    assert "use `gepjax sweep`" in str(e.value)


def test_sweep_then_report(tmp_path, capsys):
    out = tmp_path / "xor"
    assert cli.main(["sweep", str(ROOT / "configs" / "xor.toml"), "--set", "runs=2", "--set", "generations=3",
                     "--quiet", "--out", str(out)]) == 0
    assert "% of 2 runs" in capsys.readouterr().out
    (out / "report.md").unlink()
    assert cli.main(["report", str(out)]) == 0
    assert (out / "report.md").is_file() and (out / "fitness_best.png").is_file()
