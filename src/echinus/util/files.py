"""Atomic file output: a result file is either the old one or the complete new one, never half."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

STAGE_PREFIX = ".echinus-staging-"


def _umask() -> int:
    """The process umask, read without changing it where /proc allows (os.umask is racy in threads)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _as_created(path: str | os.PathLike[str], fd: int | None = None) -> None:
    """Give a mkstemp file the mode open() would have: 0666 less the umask (mkstemp makes it 0600)."""
    mode = 0o666 & ~_umask()
    if fd is not None:
        os.fchmod(fd, mode)
    else:
        os.chmod(path, mode)


def _short(p: Path) -> str:
    s = str(p)
    return s if len(s) <= 120 else f"{s[:60]}...{s[-40:]} ({len(s)} characters)"


OUTPUT_MARK = ".echinus-output"  # inside a folder a command wrote as one of its outputs: it may replace it


def check_out_dir(path: str | os.PathLike[str], flag: str = "--out", outputs: tuple[str, ...] = (),
                  folders: tuple[str, ...] = ()) -> Path:
    """Make sure ``path`` is (or can be made) a folder this process can write, before any work is done.

    An existing file, a path under a file, a read-only or immutable folder, one without permission or
    a path too long for the system is a ConfigError naming the path and the reason. The check writes
    and removes a hidden probe folder, so it tests what the system really allows (root, ACLs,
    read-only mounts). ``outputs``: the names the command will write there; one that exists as a
    folder (or anything but a file) is the user's, never replaced: refused now."""
    from echinus.util.validation import ConfigError

    p = Path(path)
    try:
        for parent in [p, *p.parents]:
            if parent.exists() and not parent.is_dir():
                what = "is a file, not a folder" if parent == p else f"is under {parent}, which is a file"
                raise ConfigError(f"{flag} {_short(p)}: {what}")
        p.mkdir(parents=True, exist_ok=True)
        os.rmdir(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=p))
    except OSError as e:
        raise ConfigError(f"{flag} {_short(p)}: cannot write there ({e.strerror or e})") from None
    check_replaceable(p, (*outputs, *folders), flag, folders)
    return p


def check_replaceable(out: Path, names: Any, flag: str = "--out", folders: tuple[str, ...] = ()) -> None:
    """Refuse (ConfigError) when one of ``names`` in ``out`` is a folder or anything but a file or a
    link: a command replaces only the files it writes, never what a user put there. ``folders``: the
    names of folder outputs; an existing folder there is replaced only if it holds OUTPUT_MARK (a
    command wrote it: ``staged_dir`` marks every folder output it commits)."""
    from echinus.util.validation import ConfigError

    for name in names:
        q = out / name
        if name in folders and q.is_dir() and not q.is_symlink() and (q / OUTPUT_MARK).is_file():
            continue
        if os.path.lexists(q) and not q.is_symlink() and not q.is_file():
            what = "a folder" if q.is_dir() else "not a file"
            raise ConfigError(f"{flag} {_short(out)}: {name} there is {what} that this command did not write; it "
                              f"would be replaced by the output {name}: move it away or give another {flag}")


class Terminated(SystemExit):
    """SIGTERM as an exception, so that ``finally`` blocks remove staging folders; exit code 143."""


@contextmanager
def sigterm_raises() -> Iterator[None]:
    """SIGTERM raises Terminated (a SystemExit, code 143) in the main thread while the block runs, so every
    ``finally`` runs (staging folders removed, worker pools stopped); a handler already set is kept."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Terminated(128 + signum)

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextmanager
def staged_dir(out: str | os.PathLike[str], flag: str = "--out", owned: tuple[str, ...] = (),
               folders: tuple[str, ...] = ()) -> Iterator[Path]:
    """A hidden staging folder inside ``out`` (same filesystem: no EXDEV on a mount point). Write every
    output into it; when the block succeeds its entries are moved into ``out`` together. If a move
    fails, the ones already moved are rolled back (``out`` keeps its old files, none of the new).
    ``owned``: every name this command can write (also those a flag turns off); an owned file the
    block did not write is an older run's output and is removed in the same commit, so ``out`` never
    mixes two runs. An existing folder of the user's under an output's name is refused, not replaced;
    ``folders``: the names of folder outputs, marked with OUTPUT_MARK so that a later run may replace them.
    The staging folder is removed in every case: an error, Ctrl-C, or SIGTERM."""
    import shutil

    outp = check_out_dir(out, flag, owned, folders)
    with sigterm_raises():
        stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=outp))
        try:
            os.chmod(stage, 0o777 & ~_umask())
            yield stage
            for name in folders:
                if (stage / name).is_dir():
                    write_text(stage / name / OUTPUT_MARK, "written by echinus; the next run of the command may "
                               "replace this folder\n")
            _commit(stage, outp, owned, flag, folders)
        finally:
            shutil.rmtree(stage, ignore_errors=True)


def _commit(stage: Path, out: Path, owned: tuple[str, ...] = (), flag: str = "--out",
            folders: tuple[str, ...] = ()) -> None:
    """Move every entry of ``stage`` into ``out`` and take the stale owned files out; all or nothing
    (old entries parked in stage/.old until the end)."""
    names = sorted(e.name for e in os.scandir(stage))
    stale = [n for n in owned if n not in names and os.path.lexists(out / n)]
    check_replaceable(out, names + stale, flag, folders)  # nothing moved yet: a user's folder stops it here
    old = stage / ".old"
    old.mkdir()
    done: list[tuple[str, bool]] = []  # (name, had an old one)
    try:
        for name in names:
            had = os.path.lexists(out / name)
            if had:
                os.replace(out / name, old / name)
            done.append((name, had))
            os.replace(stage / name, out / name)
        for name in stale:
            os.replace(out / name, old / name)
            done.append((name, True))
    except BaseException:
        for name, had in reversed(done):
            try:
                if os.path.lexists(out / name) and not os.path.lexists(stage / name):
                    os.replace(out / name, stage / name)  # take the new one back out
                if had:
                    os.replace(old / name, out / name)
            except OSError:  # pragma: no cover - the file system failed twice; keep going
                pass
        raise


@contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it over ``path`` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        _as_created(tmp, fd)
        f: IO[Any]
        with (os.fdopen(fd, mode) if "b" in mode else os.fdopen(fd, mode, encoding="utf-8", newline="")) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_text(path: str | os.PathLike[str], text: str) -> None:
    with atomic_open(path) as f:
        f.write(text)


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Strict JSON: NaN and infinities are written as null (not the NaN token other parsers reject)."""
    write_text(path, json.dumps(_finite(obj), indent=2, sort_keys=False, default=_json_default,
                                allow_nan=False) + "\n")


def _finite(o: Any) -> Any:
    import math

    import numpy as np

    if isinstance(o, float | np.floating):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite(val) for k, val in o.items()}
    if isinstance(o, list | tuple):
        return [_finite(val) for val in o]
    if isinstance(o, np.ndarray):
        return _finite(o.tolist())
    return o


def write_with(path: str | os.PathLike[str], writer: Callable[[str], None]) -> None:
    """Atomically produce ``path`` with a writer that takes a file name (matplotlib, plotly)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        writer(tmp)
        _as_created(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"cannot write {type(o).__name__} to JSON")


def write_csv(path: str | os.PathLike[str], columns: dict[str, Any], units: dict[str, str]) -> None:
    """Write equal-length columns as CSV; the header names each column with its unit, ``x [m]``.

    A column may be 2-D (T, k): it expands to ``name_0 .. name_{k-1}``.
    """
    import numpy as np

    names: list[str] = []
    blocks = []
    length = None
    for name, col in columns.items():
        a = np.asarray(col, dtype=np.float64)
        if a.ndim == 1:
            a = a[:, None]
            cols = [name]
        else:
            cols = [f"{name}_{i}" for i in range(a.shape[1])]
        if length is None:
            length = a.shape[0]
        elif a.shape[0] != length:
            raise ValueError(f"column {name!r} has {a.shape[0]} rows, expected {length}")
        u = units.get(name, "")
        names += [f"{c} [{u}]" if u else c for c in cols]
        blocks.append(a)
    data = np.hstack(blocks) if blocks else np.zeros((0, 0))
    with atomic_open(path) as f:
        f.write(",".join(names) + "\n")
        np.savetxt(f, data, delimiter=",", fmt="%.9g")


def read_csv(path: str | os.PathLike[str]) -> tuple[list[str], Any]:
    """Read a CSV written by ``write_csv``: (column names without units, (T, k) array)."""
    import io
    import warnings

    import numpy as np

    from echinus.util.validation import ConfigError, read_text

    p = Path(path)
    text = read_text(p, "file", "CSV")  # the one loading path: a binary or non-UTF-8 file is named
    try:
        header = text.split("\n", 1)[0].strip()
        if not header:
            raise ConfigError(f"{p}: empty file (no header)")
        names = [h.split(" [")[0] for h in header.split(",")]
        with warnings.catch_warnings():  # a header-only file is 0 rows, not a warning
            warnings.simplefilter("ignore", UserWarning)
            data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    except (UnicodeDecodeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"{p}: not a CSV of numbers: {e}") from None
    if data.size and data.shape[1] != len(names):
        raise ConfigError(f"{p}: {data.shape[1]} columns of data but {len(names)} in the header")
    return names, data


def read_pickle(path: str | os.PathLike[str], what: str = "checkpoint") -> Any:
    """A pickle this package wrote (a checkpoint); a truncated or foreign file is a ConfigError naming it
    (only files from the command's own --out are read: a pickle can run code, so never load one sent)."""
    import pickle

    from echinus.util.validation import ConfigError

    p = Path(path)
    try:
        with open(p, "rb") as f:
            return pickle.load(f)
    except OSError as e:
        raise ConfigError(f"{p}: cannot read the {what}: {e.strerror or e}") from None
    except Exception as e:  # noqa: BLE001 - UnpicklingError, EOFError, AttributeError of a foreign pickle, ...
        raise ConfigError(f"{p}: a damaged or foreign {what} ({type(e).__name__}: {str(e)[:120]}); remove it to "
                          "start again") from None


def read_parquet(path: str | os.PathLike[str], what: str = "results file") -> Any:
    """A Parquet table (pyarrow); a truncated or non-Parquet file is a ConfigError naming it."""
    import pyarrow.parquet as pq

    from echinus.util.validation import ConfigError

    p = Path(path)
    try:
        return pq.read_table(p)
    except OSError as e:
        raise ConfigError(f"{p}: cannot read the {what}: {e.strerror or e}") from None
    except Exception as e:  # noqa: BLE001 - ArrowInvalid and friends: a truncated or foreign file
        raise ConfigError(f"{p}: a damaged {what}, not Parquet ({type(e).__name__}: {str(e)[:120]}); move it away "
                          "to recompute its trials") from None
