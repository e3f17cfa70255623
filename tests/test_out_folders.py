"""One --out path for every command (issue 24): checked before any work, staged, nothing of the user's
replaced or deleted, and every output of a run replaced together (also those a flag turns off)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from echinus.cli import main
from echinus.util import files
from echinus.util.validation import ConfigError

RUN = ["run", "--plant", "nominal", "--path", "line", "--timeout", "1", "--quiet"]


# ---------------------------------------------------------------- the shared helpers
def test_a_users_folder_under_an_outputs_name_is_refused_not_deleted(tmp_path: Path) -> None:
    (tmp_path / "replay.html").mkdir()
    (tmp_path / "replay.html" / "mine.txt").write_text("keep me")
    with pytest.raises(ConfigError, match=r"replay.html there is a folder that this command did not write"):
        with files.staged_dir(tmp_path, owned=("replay.html",)) as st:
            (st / "replay.html").write_text("new")
    assert (tmp_path / "replay.html" / "mine.txt").read_text() == "keep me"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(files.STAGE_PREFIX)]


def test_the_commit_checks_every_name_before_moving_any(tmp_path: Path) -> None:
    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "b.txt").mkdir()
    with pytest.raises(ConfigError, match="b.txt there is a folder"):
        with files.staged_dir(tmp_path) as st:
            (st / "a.txt").write_text("new a")
            (st / "b.txt").write_text("new b")
    assert (tmp_path / "a.txt").read_text() == "old a"  # not replaced: all or nothing
    assert (tmp_path / "b.txt").is_dir()


def test_an_owned_output_not_written_this_time_is_removed_with_the_commit(tmp_path: Path) -> None:
    for name in ("x.csv", "replay.html", "notes.txt"):
        (tmp_path / name).write_text("old")
    with files.staged_dir(tmp_path, owned=("x.csv", "replay.html")) as st:
        (st / "x.csv").write_text("new")
    assert (tmp_path / "x.csv").read_text() == "new"
    assert not (tmp_path / "replay.html").exists()  # the older run's: gone together
    assert (tmp_path / "notes.txt").read_text() == "old"  # not an output: untouched


def test_an_interrupted_commit_keeps_the_old_stale_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "x.csv").write_text("old x")
    (tmp_path / "replay.html").write_text("old html")
    real = os.replace
    calls = []

    def flaky(a: object, b: object) -> None:
        calls.append((a, b))
        if str(b).endswith(os.path.join(".old", "replay.html")):
            raise KeyboardInterrupt
        real(a, b)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "replace", flaky)
    with pytest.raises(KeyboardInterrupt):
        with files.staged_dir(tmp_path, owned=("x.csv", "replay.html")) as st:
            (st / "x.csv").write_text("new x")
    monkeypatch.setattr(os, "replace", real)
    assert (tmp_path / "x.csv").read_text() == "old x"  # rolled back
    assert (tmp_path / "replay.html").read_text() == "old html"


@pytest.mark.parametrize("make", ["file", "long", "under_file"])
def test_bad_out_paths_are_clear_errors(tmp_path: Path, make: str) -> None:
    if make == "file":
        p = tmp_path / "f"
        p.write_text("x")
        want = "is a file"
    elif make == "under_file":
        (tmp_path / "f").write_text("x")
        p = tmp_path / "f" / "sub"
        want = "which is a file"
    else:
        p = tmp_path / ("d" * 5000)
        want = "cannot write there .File name too long.*5.* characters|characters.*File name too long"
    with pytest.raises(ConfigError, match=want):
        files.check_out_dir(p)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_out_folder_is_refused(tmp_path: Path) -> None:
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    try:
        with pytest.raises(ConfigError, match="cannot write there"):
            files.check_out_dir(d)
    finally:
        d.chmod(0o755)


# ---------------------------------------------------------------- the commands
def test_run_out_with_a_users_replay_folder_refuses_before_the_run(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "replay.html").mkdir()
    (tmp_path / "replay.html" / "mine.txt").write_text("keep me")
    assert main([*RUN, "--out", str(tmp_path)]) == 2
    assert "replay.html there is a folder" in capsys.readouterr().err
    assert (tmp_path / "replay.html" / "mine.txt").read_text() == "keep me"
    assert not (tmp_path / "summary.json").exists()  # refused before any work


def test_run_no_html_removes_the_older_runs_replay(tmp_path: Path) -> None:
    assert main([*RUN, "--out", str(tmp_path)]) == 0
    assert (tmp_path / "replay.html").is_file()
    assert main([*RUN, "--out", str(tmp_path), "--no-html"]) == 0
    assert not (tmp_path / "replay.html").exists()
    assert {p.name for p in tmp_path.iterdir()} == {"trajectory.csv", "summary.json", "trajectory.png"}


def test_a_too_long_out_path_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*RUN, "--out", str(tmp_path / ("x" * 5000))]) == 2
    err = capsys.readouterr().err
    assert "File name too long" in err and "Traceback" not in err and len(err) < 400


def test_a_full_disk_is_a_clear_error_not_a_traceback(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    import errno

    def full(*_a: object, **_k: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp_path / "trajectory.csv"))

    monkeypatch.setattr(files, "write_csv", full)
    assert main([*RUN, "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "No space left on device" in err and "trajectory.csv" in err
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(files.STAGE_PREFIX)]


def test_calibrate_interrupted_while_writing_keeps_the_earlier_calibration(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    # The case: Ctrl-C right after model.toml was replaced left the new model beside the old report.
    from echinus.calibration import report as cr
    from echinus.control.routes import Route
    from echinus.eval.runs import RunConfig, execute, write_run

    cfg = RunConfig(plant="prototype", prototype=3, seed=1, path=Route.preset("line"), timeout=8.0)
    run, score, extra = execute(cfg, progress=False)
    write_run(tmp_path / "run", cfg, run, score, extra, html=False, plot=False)
    out = tmp_path / "cal"
    out.mkdir()
    old = {name: f"old {name}" for name in cr.CALIBRATE_OUTPUTS}
    for name, text in old.items():
        (out / name).write_text(text)
    real = files.write_text

    def ctrl_c_at_the_report(path: object, text: str) -> None:
        if str(path).endswith("report.md"):
            raise KeyboardInterrupt
        real(path, text)  # type: ignore[arg-type]

    monkeypatch.setattr(files, "write_text", ctrl_c_at_the_report)
    with pytest.raises(KeyboardInterrupt):
        cr.calibrate([tmp_path / "run"], out, per_run=3, max_iter=1, progress=False)
    assert {p.name: p.read_text() for p in out.iterdir()} == old  # all old, nothing new, no debris
    monkeypatch.setattr(files, "write_text", real)
    cr.calibrate([tmp_path / "run"], out, per_run=3, max_iter=1, progress=False)
    assert all((out / name).read_text() != old[name] for name in ("model.toml", "fit.json", "report.md"))


@pytest.mark.parametrize("command", ["tune", "sweep"])
def test_tune_and_sweep_refuse_a_users_folder_under_an_outputs_name_first(command: str, tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("cma" if command == "tune" else "pyarrow")
    f = tmp_path / "c.toml"
    f.write_text("[tune]\ngenerations = 1\n" if command == "tune" else '[sweep.grid]\n"gait.alpha_deg" = [10.0]\n')
    out = tmp_path / "o"
    name = "gait.toml" if command == "tune" else "results.parquet"
    (out / name).mkdir(parents=True)
    assert main([command, str(f), "--out", str(out), "--quiet"]) == 2
    assert f"{name} there is a folder that this command did not write" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == [name]  # nothing was computed or written


def test_a_folder_output_is_replaced_only_when_a_command_wrote_it(tmp_path: Path) -> None:
    # echinus reproduce writes calibrated/ (a folder of run folders): its own earlier one is replaced,
    # a user's folder of that name is refused before any work
    out = tmp_path / "out"
    for k in (1, 2):
        with files.staged_dir(out, folders=("calibrated",)) as d:
            (d / "calibrated").mkdir()
            (d / "calibrated" / "run.txt").write_text(f"run {k}")
    assert (out / "calibrated" / "run.txt").read_text() == "run 2"
    assert (out / "calibrated" / files.OUTPUT_MARK).is_file()
    (tmp_path / "user" / "calibrated").mkdir(parents=True)
    (tmp_path / "user" / "calibrated" / "mine.txt").write_text("keep")
    with pytest.raises(ConfigError, match="calibrated"):
        files.check_out_dir(tmp_path / "user", folders=("calibrated",))
    assert (tmp_path / "user" / "calibrated" / "mine.txt").read_text() == "keep"
