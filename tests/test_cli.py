"""The CLI's contract: typed errors become one line on stderr and exit status 2."""

import subprocess
import sys


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "graspexp.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_help_lists_commands():
    r = run("--help")
    assert r.returncode == 0
    assert "density" in r.stdout


def test_unknown_command_is_a_usage_error():
    r = run("no-such-command")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr


def test_graspexp_error_is_one_line_exit_2(monkeypatch, capsys):
    import pytest

    from graspexp import cli
    from graspexp.errors import ConfigError

    @cli.app.command("explode-for-test", hidden=True)
    def _explode():
        raise ConfigError("configs/x.yaml: trials.successes: must be positive")

    monkeypatch.setattr(sys, "argv", ["graspexp", "explode-for-test"])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.strip() == "error: configs/x.yaml: trials.successes: must be positive"
