"""Output folders (issue 13): checked before any work, staged inside, all-or-nothing, no debris, umask."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from echinus.cli import main
from echinus.util import files
from echinus.util.validation import ConfigError


def _staging(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(files.STAGE_PREFIX)]


def test_out_an_existing_file_is_refused_before_simulating(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    from echinus.sim.world import World

    f = tmp_path / "taken"
    f.write_text("x")
    ran = []
    monkeypatch.setattr(World, "rollout", lambda self, *a: ran.append(1))  # the simulation: must not be reached
    assert main(["simulate", "--out", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"--out {f}: is a file" in err and "Traceback" not in err
    assert ran == [] and f.read_text() == "x"


@pytest.mark.parametrize("cmd", [["run", "--path", "line"], ["gait", "--path", "line"], ["demo"],
                                 ["reproduce", "--only", "1"]])
def test_every_command_checks_out_first(tmp_path: Path, capsys: pytest.CaptureFixture[str], cmd: list[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    under = f / "sub"
    assert main([*cmd, "--out", str(under), "--quiet"]) == 2
    assert f"--out {under}: is under {f}, which is a file" in capsys.readouterr().err


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores folder permissions")
def test_read_only_folder_is_refused(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(ConfigError, match=f"--out {ro}: cannot write there"):
            files.check_out_dir(ro)
    finally:
        ro.chmod(0o755)


def test_export_mjcf_out_an_existing_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mujoco")
    assert main(["export-mjcf", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"--out {tmp_path}: is a folder" in err and "Traceback" not in err
    assert main(["export-mjcf", "--out", str(tmp_path / "m.xml"), "--hfield-files"]) == 0
    assert (tmp_path / "m.xml").is_file() and _staging(tmp_path) == []


def _write_pair(stage: Path, tag: str) -> None:
    for name in ("a.txt", "b.txt", "c.txt"):
        files.write_text(stage / name, f"{tag} {name}")


def test_staged_outputs_move_in_together_and_respect_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o027)
    try:
        with files.staged_dir(tmp_path / "out") as stage:
            assert stage.parent == tmp_path / "out"  # inside the folder: one filesystem, no EXDEV
            _write_pair(stage, "new")
            assert not (tmp_path / "out" / "a.txt").exists()  # nothing visible before the end
    finally:
        os.umask(old)
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "b.txt", "c.txt"]
    assert stat.S_IMODE((out / "a.txt").stat().st_mode) == 0o640  # 0666 less the umask, not mkstemp's 0600


def test_a_rename_failing_halfway_rolls_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    with files.staged_dir(out) as stage:
        _write_pair(stage, "old")
    real = os.replace
    calls = []

    def flaky(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        calls.append((src, dst))
        if len(calls) == 4:  # a.txt parked and moved in, b.txt parked; its move in fails
            raise OSError(28, "No space left on device")
        real(src, dst)

    with pytest.raises(OSError, match="No space"):
        with files.staged_dir(out) as stage:
            _write_pair(stage, "new")
            monkeypatch.setattr(os, "replace", flaky)
    monkeypatch.setattr(os, "replace", real)
    assert len(calls) > 4  # the rollback ran
    assert {p.name: p.read_text() for p in out.iterdir()} == {n: f"old {n}" for n in ("a.txt", "b.txt", "c.txt")}


def test_an_error_or_ctrl_c_while_writing_leaves_no_debris(tmp_path: Path) -> None:
    out = tmp_path / "out"
    for exc in (RuntimeError("plot failed"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with files.staged_dir(out) as stage:
                files.write_text(stage / "a.txt", "half")
                raise exc
        assert list(out.iterdir()) == []


def test_sigterm_while_writing_removes_the_staging_folder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    files.write_text(out / "a.txt", "old")
    code = textwrap.dedent(f"""
        import os, signal, sys
        from pathlib import Path
        from echinus.util import files
        with files.staged_dir({str(out)!r}) as stage:
            (stage / "a.txt").write_text("new")
            print(stage, flush=True)
            os.kill(os.getpid(), signal.SIGTERM)
            signal.pause()  # not reached: the handler raises
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 143, r.stderr
    assert not Path(r.stdout.strip()).exists()
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"] and (out / "a.txt").read_text() == "old"


def test_run_outputs_are_replaced_as_a_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import echinus.eval.runs as runs

    out = tmp_path / "run"
    assert main(["run", "--path", "line", "--plant", "nominal", "--timeout", "20", "--out", str(out), "--quiet",
                 "--no-html"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken_plot(*a: object, **k: object) -> None:
        raise RuntimeError("the plot failed")

    monkeypatch.setattr("echinus.eval.plots.plot_run", broken_plot)
    with pytest.raises(RuntimeError):
        cfg = runs.RunConfig(plant="nominal", timeout=20.0, seed=5)
        run, score, extra = runs.execute(cfg, progress=False)
        runs.write_run(out, cfg, run, score, extra, html=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the old outputs, no debris


def test_files_are_written_with_the_mode_open_would_give(tmp_path: Path) -> None:
    old = os.umask(0o002)
    try:
        files.write_json(tmp_path / "x.json", {"a": np.float64(1.0)})
        files.write_with(tmp_path / "y.bin", lambda p: Path(p).write_bytes(b"1"))
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "x.json").stat().st_mode) == 0o664
    assert stat.S_IMODE((tmp_path / "y.bin").stat().st_mode) == 0o664
