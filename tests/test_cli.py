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


def one_line_error(r, needle):
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert needle in lines[0], lines[0]


def test_learn_and_evaluate_reject_bad_input_before_writing(tmp_path):
    out = tmp_path / "out"
    one_line_error(run("learn", "teapot", "--out", str(out)), "teapot")
    one_line_error(run("learn", "pan", "--out", str(out), "--set", "learn.successes=many"),
                   "learn.successes")  # fmt: skip
    one_line_error(run("learn", "pan", "--out", str(out), "--set", "nonsense"), "KEY=VALUE")
    one_line_error(run("learn", "pan", "--out", str(out), "--set", "learn.sucesses=3"),
                   "learn.sucesses")  # fmt: skip
    one_line_error(
        run("learn", "pan", "--out", str(out), "--successes", "50", "--set", "learn.max_trials=10"),
        "impossible quota",
    )
    bad = tmp_path / "bad.yaml"
    bad.write_text("learn: {successes: [\n")
    one_line_error(run("learn", "pan", "--config", str(bad)), "malformed YAML")
    one_line_error(run("evaluate", "pan", "--out", str(out)), "graspexp learn pan")
    assert not out.exists()  # nothing was written for any of them


def test_table_errors(tmp_path):
    one_line_error(run("table", str(tmp_path / "nowhere")), "no such run folder")
    one_line_error(run("table", str(tmp_path)), "no trials.mcap")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "trials.mcap").write_bytes(b"this is not an mcap file")
    one_line_error(run("table", str(tmp_path)), "not an MCAP file")
    one_line_error(run("table", "--format", "xml", str(tmp_path)), "xml")
