"""Result files of ``acas-marl evaluate --out``: ``episodes.csv`` (one row per episode and run),
``trajectories.npz`` (the recorded tracks) and ``summary.json``; :class:`ResultDirectory`,
which puts them in place all at once; and the CSV readers of ``acas-marl plot``, which answer a
cut or corrupt file with one :class:`~acas_marl.errors.UserError` naming its line.

A result directory is written whole or not at all: the files go into a staging directory beside
``--out`` (same filesystem), which then takes the place of ``--out`` in one rename (Linux
``renameat2(RENAME_EXCHANGE)``; elsewhere two renames, the old set restored by the next run if
one was killed between them). A reader sees the old complete set or the new one; files of an
older run never survive into the new set. A lock file beside ``--out``
(``.NAME.evaluate.lock``, ``flock``: released by the kernel when a run dies) refuses a second
run into the same directory while one is writing it. Where the folder above ``--out`` cannot be
written but ``--out`` itself can, the files are staged inside ``--out`` and renamed into place
one by one, ``summary.json`` removed first and written last, so that a summary never describes
files that are not complete.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import errno
import json
import os
import re
import shutil
import stat
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: an O_EXCL lock file instead
    fcntl = None  # type: ignore[assignment]

from acas_marl.errors import UserError
from acas_marl.evaluation.engine import TRAJECTORY_FIELDS, EpisodeResults, d_safe, primary_aircraft
from acas_marl.sim.core import (
    ACCUMULATOR_FIELDS,
)
from acas_marl.sim.outcome import Outcome
from acas_marl.sim.scenario import Scenario

CSV_FIELDS: tuple[str, ...] = (
    "run", "episode", "seed", "outcome", "nmac", "steps", "t_end", "path_length", "min_d_sep",
    "min_abs_d_cpa", "time_threat", "cost_sum", "return",
)
_PER_AIRCRAFT = ("outcome", "path_length", "min_d_sep", "min_abs_d_cpa", "time_threat",
                 "cost_sum", "return", "t_end")


def _extra_aircraft(scenario: Scenario) -> list[int]:
    """Aircraft with their own columns in episodes.csv: every other one that has a goal or
    learns (scripted traffic without a goal, like the paper's, adds nothing of its own)."""
    i0 = primary_aircraft(scenario)
    return [
        i for i, ac in enumerate(scenario.aircraft)
        if i != i0 and (ac.goal is not None or ac.control == "learn")
    ]


def csv_header(scenario: Scenario) -> list[str]:
    """Columns of episodes.csv: the primary aircraft's, then ``<agent>.<field>`` of the other
    aircraft with a goal or a learning controller (cooperative scenarios)."""
    cols = list(CSV_FIELDS)
    for i in _extra_aircraft(scenario):
        cols += [f"{scenario.aircraft[i].name}.{f}" for f in _PER_AIRCRAFT]
    return cols


def write_episodes_csv(path: Path, runs: Mapping[str, EpisodeResults]) -> None:
    """One row per episode per run (floats written exactly, ``repr``-style; inf as ``inf``)."""
    first = next(iter(runs.values()))
    sc = first.scenario
    i0 = primary_aircraft(sc)
    extra = _extra_aircraft(sc)
    fi = {f: ACCUMULATOR_FIELDS.index(f) for f in ACCUMULATOR_FIELDS}
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(csv_header(sc))
        for name, res in runs.items():
            n = res.n
            names = np.array([o.label for o in Outcome if o >= 0])  # indexed by the code
            outc = np.clip(res.outcome, 0, 3)
            cols: list[list[Any]] = [
                [name] * n, list(range(n)), res.seeds.tolist(), names[outc[:, i0]].tolist(),
                res.nmac.astype(int).tolist(), res.steps.tolist(),
            ]
            cols += [res.acc[:, i0, fi[k]].tolist() for k in CSV_FIELDS[6:]]
            for i in extra:
                cols.append(names[outc[:, i]].tolist())
                cols += [res.acc[:, i, fi[k]].tolist() for k in _PER_AIRCRAFT[1:]]
            w.writerows(zip(*cols, strict=True))


def write_trajectories(path: Path, runs: Mapping[str, EpisodeResults]) -> None:
    """The recorded per-step fields of each run in one compressed .npz.

    Keys: ``<run>`` (K, L, N, F) float32 (NaN after an episode ends), ``<run>_seeds``,
    ``<run>_outcome`` (K, N) status codes, ``fields``, ``agents``, ``stride``, ``dt``.
    """
    first = next(iter(runs.values()))
    sc = first.scenario
    arrays: dict[str, Any] = {
        "fields": np.array(TRAJECTORY_FIELDS),
        "agents": np.array(sc.agents),
        "stride": np.array(first.traj_stride),
        "dt": np.array(sc.dt),
        "primary": np.array(primary_aircraft(sc)),
        "d_safe": np.array(d_safe(sc, primary_aircraft(sc))),
        "r_nmac": np.array(sum(sorted(a.r_collision for a in sc.aircraft)[:2])),
    }
    for name, res in runs.items():
        if res.trajectories is None:
            continue
        K = res.trajectories.shape[0]
        arrays[name] = res.trajectories
        arrays[f"{name}_seeds"] = res.seeds[:K]
        arrays[f"{name}_outcome"] = res.outcome[:K]
    np.savez_compressed(path, **arrays)




# --- the readers (acas-marl plot) -------------------------------------------------------------
def read_csv(path: Path, needed: tuple[str, ...], what: str) -> tuple[list[str], list[list[str]],
                                                                         list[int]]:
    """Header, rows and their line numbers of a CSV that must have the columns ``needed``.

    Raises:
        UserError: unreadable, not text, no header, a missing column, or a row whose number
            of fields is not the header's (a file cut short or corrupt), named by its line.
    """
    rows: list[list[str]] = []
    lines: list[int] = []
    try:
        with open(path, newline="") as f:
            reader = csv.reader(f)
            try:
                header = next(reader, None)
                if header is None:
                    raise UserError(f"{path} is empty; not {what}")
                missing = [c for c in needed if c not in header]
                if missing:
                    raise UserError(f"{path}: not {what} (no {missing[0]!r} column)")
                for row in reader:
                    if not row:
                        continue
                    if len(row) != len(header):
                        raise UserError(
                            f"{path} line {reader.line_num}: {len(row)} fields where the header "
                            f"has {len(header)} (the file is cut short or corrupt)")
                    rows.append(row)
                    lines.append(reader.line_num)
            except csv.Error as exc:
                raise UserError(f"{path} line {reader.line_num}: not CSV ({exc})") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file; not {what}") from None
    return header, rows, lines


def number_column(path: Path, column: str, values: list[str], lines: list[int]) -> np.ndarray:
    """The ``values`` of a CSV column as floats; UserError naming the first line that is not a
    number (``lines``: the line of each value)."""
    try:
        return np.asarray(values, dtype=np.float64)
    except ValueError:
        for v, line in zip(values, lines, strict=True):
            try:
                float(v)
            except ValueError:
                raise UserError(f"{path} line {line}: {column} = {v[:40]!r} is not a "
                                "number") from None
        raise  # pragma: no cover


def read_episodes(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """episodes.csv as ``{run: {column: array}}`` (numbers as float, outcome as str).

    Raises:
        UserError: the file is not a complete episodes.csv (:func:`read_csv`), or a number
            column holds something else.
    """
    header, rows, lines = read_csv(path, CSV_FIELDS, "an episodes.csv (acas-marl evaluate)")
    ir = header.index("run")
    runs: dict[str, tuple[list[list[str]], list[int]]] = {}
    for row, line in zip(rows, lines, strict=True):
        got = runs.setdefault(row[ir], ([], []))
        got[0].append(row)
        got[1].append(line)
    out: dict[str, dict[str, np.ndarray]] = {}
    for run, (r, ln) in runs.items():
        conv: dict[str, np.ndarray] = {}
        for j, k in enumerate(header):
            v = [row[j] for row in r]
            if k == "run" or k.endswith("outcome"):
                conv[k] = np.asarray(v)
            else:
                conv[k] = number_column(path, k, v, ln)
        out[run] = conv
    return out


def write_summary(path: Path, summary: Mapping[str, Any]) -> None:
    """``summary.json``: indented JSON, NaN refused (a summary is read by other tools)."""
    with open(path, "w") as f:
        json.dump(summary, f, indent=2, allow_nan=False)
        f.write("\n")


# --- the result directory ----------------------------------------------------------------------
#: What an evaluation directory holds: its files, and the figures ``acas-marl plot`` writes there.
RESULT_FILES: tuple[str, ...] = ("summary.json", "episodes.csv", "trajectories.npz")
FIGURE_FILES: tuple[str, ...] = (
    "trajectories_policy.png", "trajectories_baseline.png", "separation.png", "threat_time.png",
    "mission.png", "training.png", "reward_components.png",
)
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _exchange(a: Path, b: Path) -> bool:
    """Swap the directories ``a`` and ``b`` in one step (Linux ``renameat2``); False where the
    system or the filesystem cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):  # pragma: no cover - glibc < 2.28
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):  # pragma: no cover
        return False
    raise OSError(err, os.strerror(err), str(b))  # pragma: no cover


def _fsync(path: Path) -> None:
    """Flush a file or a folder to disk (a folder where the system allows it)."""
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class ResultDirectory:
    """``--out DIR`` of ``acas-marl evaluate``: the lock, the checks, and the staging directory
    that the files are written to and that :meth:`commit` puts in place (module docstring).

    Entering takes the lock, refuses a directory that holds results (unless ``overwrite``) or
    files that are not an evaluation's, and creates the staging directory, so that a place that
    cannot be written is found before the run; leaving removes whatever was not committed (and
    the old set a commit replaced) and releases the lock.

    Args:
        path: the ``--out`` directory (created by the commit when it does not exist).
        overwrite: replace the results already there.
        option: how messages name it (default ``"--out PATH"``).

    Attributes:
        staging: the folder to write the files to, while entered.
        replaced: the names of the old set that the commit replaces.
    """

    def __init__(self, path: str | os.PathLike[str], overwrite: bool = False,
                 option: str | None = None) -> None:
        self.path = Path(path)
        self.target = Path(os.path.realpath(self.path))
        self.overwrite = overwrite
        self.option = option if option is not None else f"--out {path}"
        self.staging: Path | None = None
        self.replaced: list[str] = []
        self._lock_fd: int | None = None
        self._lock_path: Path | None = None
        self._in_place = False
        self._prefix = ""

    def __enter__(self) -> ResultDirectory:
        target = self.target
        if target.exists() and not target.is_dir():
            raise UserError(f"{self.option}: exists and is not a directory")
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"{self.option}: cannot create {target.parent} "
                            f"({_reason(exc)})") from None
        exists = target.is_dir()
        if exists and not os.access(target, os.W_OK | os.X_OK):
            raise UserError(f"{self.option}: the directory is not writable")
        cwd = Path.cwd().resolve()
        # a folder above that cannot be written, or the shell's own folder: files one by one
        self._in_place = exists and (not os.access(target.parent, os.W_OK | os.X_OK)
                                     or cwd == target or target in cwd.parents)
        home = target if self._in_place else target.parent
        self._prefix = ".evaluate" if self._in_place else f".{target.name}.evaluate"
        try:
            self._lock(home / f"{self._prefix}.lock")
            self._recover(home)
            self._check_contents()
            self.staging = Path(tempfile.mkdtemp(prefix=f"{self._prefix}-new-", dir=home))
        except OSError as exc:
            self._release()
            raise UserError(f"{self.option}: cannot write in {home} ({_reason(exc)})") from None
        except BaseException:
            self._release()
            raise
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
        self._release()

    # -- the lock ---------------------------------------------------------------------------
    def _busy(self, path: Path) -> UserError:
        try:
            pid = path.read_text().strip()
        except OSError:
            pid = ""
        who = f"(pid {pid}) " if pid.isdigit() else ""
        return UserError(f"{self.option}: another acas-marl evaluate {who}is writing this "
                         f"directory (lock {path}); wait for it to end or choose another --out")

    def _lock(self, path: Path) -> None:
        if fcntl is None:  # pragma: no cover - not POSIX
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                raise self._busy(path) from None
        else:
            for _ in range(10):
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError as exc:
                    os.close(fd)
                    if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                        raise self._busy(path) from None
                    raise
                try:  # the run before may have removed the file as we locked it
                    same = os.stat(path).st_ino == os.fstat(fd).st_ino
                except FileNotFoundError:
                    same = False
                if same:
                    break
                os.close(fd)
            else:  # pragma: no cover
                raise self._busy(path)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._lock_fd, self._lock_path = fd, path

    def _release(self) -> None:
        if self._lock_fd is None:
            return
        if self._lock_path is not None:
            with contextlib.suppress(OSError):
                os.unlink(self._lock_path)
        os.close(self._lock_fd)
        self._lock_fd = None

    # -- the checks -------------------------------------------------------------------------
    def _recover(self, home: Path) -> None:
        """What killed runs left (under the lock, so no run is using it): a staging folder is
        removed; an old set moved aside by a run killed between its two renames comes back."""
        pattern = re.compile(re.escape(self._prefix) + r"-(new|old)-[A-Za-z0-9_]+")
        left = sorted(p for p in home.iterdir() if pattern.fullmatch(p.name) and p.is_dir())
        old = [p for p in left if "-old-" in p.name[len(self._prefix):]]
        if not self._in_place and old and not self.target.exists():
            os.rename(old[-1], self.target)
        for p in left:
            if p.exists():
                shutil.rmtree(p, ignore_errors=True)

    def _check_contents(self) -> None:
        if not self.target.is_dir():
            return
        names = sorted(p.name for p in self.target.iterdir()
                       if not p.name.startswith(".evaluate"))
        known = set(RESULT_FILES) | set(FIGURE_FILES)
        other = [n for n in names if n not in known]
        if other:
            shown = ", ".join(other[:3]) + (", ..." if len(other) > 3 else "")
            raise UserError(f"{self.option}: the directory holds files that are not evaluation "
                            f"results ({shown}); choose a new or empty directory")
        if names and not self.overwrite:
            raise UserError(f"{self.option}: already holds evaluation results "
                            f"({', '.join(n for n in names if n in RESULT_FILES) or names[0]}); "
                            "pass --overwrite to replace them, or choose another directory")
        self.replaced = names

    # -- the commit -------------------------------------------------------------------------
    def commit(self) -> None:
        """Put the staged files in place of the directory's old contents, all at once.

        Raises:
            UserError: the system refused a rename (the old set stays in place).
        """
        if self.staging is None:
            raise RuntimeError("ResultDirectory.commit outside its with block")
        for p in self.staging.iterdir():
            _fsync(p)
        _fsync(self.staging)
        try:
            if self._in_place:
                self._commit_in_place(self.staging)
                _fsync(self.target)
            else:
                self._commit_swap(self.staging)
                _fsync(self.target.parent)
        except OSError as exc:
            raise UserError(f"{self.option}: cannot put the results in place "
                            f"({_reason(exc)})") from None

    def _commit_swap(self, staging: Path) -> None:
        target = self.target
        if target.is_dir():
            os.chmod(staging, stat.S_IMODE(target.stat().st_mode))
        else:
            os.chmod(staging, 0o777 & ~_umask())
        if not target.exists():
            os.rename(staging, target)
            self.staging = None
        elif _exchange(staging, target):
            # staging now holds the old set, which __exit__ removes: if a file that is not a
            # result appeared in the directory during the run, swap back and refuse
            known = set(RESULT_FILES) | set(FIGURE_FILES)
            other = sorted(p.name for p in staging.iterdir()
                           if p.name not in known and not p.name.startswith(".evaluate"))
            if other:
                if not _exchange(staging, target):  # pragma: no cover - it just worked
                    raise OSError("could not restore the directory's files")
                self.staging = None  # keep the new results where they are
                raise UserError(
                    f"{self.option}: files that are not evaluation results appeared in the "
                    f"directory during the run ({', '.join(other[:3])}); nothing was replaced; "
                    f"the new results are kept in {staging} until the next evaluate into it"
                )
        else:  # pragma: no cover - no renameat2: two renames (_recover heals a kill between)
            old = staging.with_name(staging.name.replace("-new-", "-old-", 1))
            os.rename(target, old)
            os.rename(staging, target)
            self.staging = old

    def _commit_in_place(self, staging: Path) -> None:
        target = self.target
        with contextlib.suppress(FileNotFoundError):  # first: no summary of a set in change
            os.unlink(target / "summary.json")
        new = sorted((p.name for p in staging.iterdir()), key=lambda n: n == "summary.json")
        for name in self.replaced:
            if name not in new:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(target / name)
        for name in new:  # summary.json last
            os.replace(staging / name, target / name)
