"""The ``gepjax`` command in-process: errors name the key, ``run`` refuses
multi-variant configs, and ``report`` rebuilds a results folder."""

import pathlib

from gepjax.experiments import cli

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _user_error_line(capsys, argv) -> str:
    """A user error: exit status 2 and exactly one stderr line ``gepjax: ...``."""
    assert cli.main(argv) == cli.EXIT_USER_ERROR == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gepjax: "), err
    return lines[0]


def test_unknown_key_is_a_clear_error(capsys):
    line = _user_error_line(capsys, ["sweep", str(ROOT / "configs" / "gepnn-ramp.toml"), "--set", "activaton=ramp"])
    assert "activaton" in line and "activation" in line


def test_run_refuses_a_sweep_config(capsys):
    line = _user_error_line(capsys, ["run", str(ROOT / "configs" / "table4.toml")])
    assert "use `gepjax sweep`" in line


def test_sweep_then_report(tmp_path, capsys):
    out = tmp_path / "xor"
    assert (
        cli.main(
            [
                "sweep",
                str(ROOT / "configs" / "xor.toml"),
                "--set",
                "runs=2",
                "--set",
                "generations=3",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "% of 2 runs" in capsys.readouterr().out
    (out / "report.md").unlink()
    assert cli.main(["report", str(out)]) == 0
    assert (out / "report.md").is_file() and (out / "fitness_best.png").is_file()
