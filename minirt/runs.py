"""The run folder and the files made from it: every file name and field, and the one reader and writer of each.

A run folder (``python -m minirt train --out DIR``, or one run of a sweep) holds :data:`METRICS`,
:data:`EPISODES` and :data:`EVALS` (appended as training goes, :func:`append_csv`; with ``tensorboard=True``
also TensorBoard event files in :data:`TENSORBOARD`), :data:`PROVENANCE` (command, config, seed, minirt
commit, versions; steps and wall time when finished: :func:`is_finished`), :data:`CHECKPOINT` (everything
needed to resume exactly, with its checksum: :func:`write_checkpoint`, :func:`read_checkpoint`) and
:data:`PREVIOUS_CHECKPOINT` (the one before, kept in case the last one is damaged). While a run trains, its
process holds :data:`LOCK` in the folder (:func:`hold_folder`): a second process that tries to write the same
run is refused. :class:`RunFiles` writes all of them for a training run.

A sweep archives the :data:`RECORD_FILES` of each finished run (``results/runs/<name>/<run>/``) and makes
from them its summary (``results/<name>.csv``, :data:`SUMMARY_FIELDS`) and learning curves
(``results/<name>_curves.csv``, :data:`CURVE_FIELDS`), each written whole by :func:`write_csv`. Every CSV
file minirt reads back (a summary, curves, a run's evaluations or episodes) goes through :func:`read_csv`,
which checks it first: such files are handed around, and a damaged or foreign one gets a ``ValueError``
naming the file and line.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import math
import os
import re
from pathlib import Path

import numpy as np

try:
    import fcntl
except ImportError:  # Windows: no advisory locks, and no check
    fcntl = None

from .checks import (atomic_write, check_writable, open_append, open_regular, read_file, read_json,
                     remove_stale_temps, shown, write_json)
from .plain import check_tensors, from_plain, to_plain
from .provenance import command_line, git_commit, record

#: The run's provenance (command, config, seed, commit, machine, versions; steps and wall time when finished).
PROVENANCE = "provenance.json"
#: One row per metrics row of the training loop (the algorithm's ``METRIC_FIELDS``).
METRICS = "metrics.csv"
#: One row per episode that ended (:data:`EPISODE_FIELDS`).
EPISODES = "episodes.csv"
#: One row per evaluation and policy (:data:`EVAL_FIELDS`).
EVALS = "eval.csv"
#: The last checkpoint (:func:`write_checkpoint`).
CHECKPOINT = "checkpoint.pt"
#: The checkpoint before the last one, kept in case the last one is damaged.
PREVIOUS_CHECKPOINT = "checkpoint.prev.pt"
#: The lock file a training process holds (:func:`hold_folder`).
LOCK = ".lock"
#: The folder of TensorBoard's event files (``tensorboard=True``).
TENSORBOARD = "tensorboard"
#: What the archive (``results/runs/<name>/<run>/``) keeps of a finished run, all but the checkpoint.
RECORD_FILES = (PROVENANCE, METRICS, EPISODES, EVALS)
#: The checkpoints a run may resume from, the last one first.
CHECKPOINTS = (CHECKPOINT, PREVIOUS_CHECKPOINT)
#: The columns of :data:`EPISODES`, one row per episode that ended.
EPISODE_FIELDS = ["env_steps", "return", "length"]
#: The columns of :data:`EVALS`, one row per evaluation and policy.
EVAL_FIELDS = ["agent_steps", "policy", "episodes", "return_mean", "return_se", "length_mean", "unfinished"]
#: The columns of a sweep's summary, ``results/<name>.csv`` (:func:`minirt.sweep.aggregate`).
SUMMARY_FIELDS = ["env_id", "variant", "delta", "n_seeds", "seeds", "steps", "env_steps", "final_return_mean",
                  "final_return_se", "final_returns", "eval_return_mean", "eval_return_se", "eval_episodes", "eval_length_mean",
                  "sampled_eval_return_mean", "sampled_eval_return_se", "wall_time_s", "minirt_commit", "command"]
#: The columns of a sweep's learning curves, ``results/<name>_curves.csv``.
CURVE_FIELDS = ["env_id", "variant", "delta", "env_steps", "n_seeds", "return_mean", "return_se", "seeds",
                "steps", "minirt_commit", "command"]
#: The spans of env steps a learning curve has (:func:`binned_returns`).
CURVE_BINS = 20

_FLOATS = ("final_return_mean", "final_return_se", "eval_return_mean", "eval_return_se", "eval_length_mean",
           "sampled_eval_return_mean", "sampled_eval_return_se", "wall_time_s",
           "return_mean", "return_se", "length_mean", "return")
_INTS = ("n_seeds", "steps", "env_steps", "agent_steps", "episodes", "unfinished", "length")
_PAIRS = ("final_return", "eval_return", "sampled_eval_return", "return")  # <name>_mean with its <name>_se

SUMMARY_COLUMNS = ("env_id", "variant", "delta", "n_seeds", "seeds", "steps", "final_return_mean", "final_return_se",
                   "eval_return_mean", "eval_return_se", "minirt_commit")
"""The columns a summary (``results/<name>.csv``) must have; :func:`minirt.sweep.aggregate` writes more."""
CURVE_COLUMNS = ("env_id", "variant", "delta", "env_steps", "n_seeds", "return_mean", "return_se")
"""The columns a learning-curve file (``results/<name>_curves.csv``) must have."""
EVAL_COLUMNS = ("agent_steps", "episodes", "return_mean", "return_se", "length_mean", "unfinished")
"""The columns a run's :data:`EVALS` must have (``policy`` came later, and a file without it is the
deterministic policy's)."""
MAX_RESULTS_BYTES = 64 * 2**20
"""The largest CSV file :func:`read_csv` reads (the biggest stored one is under 1 MB)."""



# ------------------------------------------------------------------ CSV files
def read_text(path) -> str:
    """The text of a file minirt reads back (a CSV or JSON file of results), or a ``ValueError`` naming it:
    missing, a link or not a regular file, larger than :data:`MAX_RESULTS_BYTES` (:func:`minirt.checks.read_file`),
    binary, not UTF-8. A byte-order mark is dropped."""
    path = Path(path)
    if not os.path.lexists(path):
        raise ValueError(f"no stored results at {path}; make them with python -m minirt sweep "
                         "configs/<name>.yaml")
    data = read_file(path, MAX_RESULTS_BYTES, "results file of minirt")
    if b"\0" in data:
        raise ValueError(f"{path} holds binary data (a NUL byte at offset {data.index(bytes(1))}); not a CSV file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise ValueError(f"{path} is not UTF-8 text (byte {error.start}); not a CSV file of results") from None


#: A number as minirt writes one, in ASCII digits with an optional sign, point and exponent (``float`` alone
#: would also take ``1_000``, Arabic-Indic and full-width digits, and surrounding spaces).
NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:inf|infinity)", re.ASCII | re.I)


def _number(path, line, key, text, kind):
    """``text`` of column ``key`` as a float (``""`` and ``nan``: missing) or a non-negative int."""
    where = f"{path}, line {line}, column {key}"
    if text.lower() in ("", "nan"):
        value = math.nan
    elif NUMBER.fullmatch(text):
        value = float(text)
    else:
        raise ValueError(f"{where}: {text[:40]!r} is not a number")
    if math.isinf(value):
        raise ValueError(f"{where}: {text[:40]!r} is not a finite number")
    if kind is int:
        if not (value >= 0 and value == int(value)):
            raise ValueError(f"{where}: {text[:40]!r} is not a whole number >= 0")
        return int(value)
    return value


def _check_delta(text: str, name: str) -> None:
    """``text`` is a δ of a run: a rational (``1/2``) or a random one (``1:1/4,2:3/4``)."""
    from .timing import Timing

    try:
        Timing(text, num_layers=1)  # reads either form, as a run's config does
    except ValueError as error:
        raise ValueError(f"{name}: {text[:40]!r} is not a delta ({str(error)[:200]})") from None


def read_csv(path, required: tuple[str, ...], key: tuple[str, ...] = (), summary: bool = False) -> list[dict]:
    """The rows of a CSV file minirt wrote (a summary, curves, a run's evaluations or episodes), numbers as
    numbers, each checked: the file is a UTF-8 text CSV with the
    ``required`` columns; every row has as many fields as the header; numbers are finite (``nan`` or empty:
    missing); a standard error is >= 0, present where its mean is (unless under 2 seeds) and missing where it
    is missing; in a ``summary``, the per-seed lists match ``n_seeds``; no two rows share the ``key`` columns. Else a
    ``ValueError`` naming the file and line."""
    path = Path(path)
    reader = csv.DictReader(io.StringIO(read_text(path), newline=""))
    try:
        header = reader.fieldnames
        if not header:
            raise ValueError(f"{path} is empty; a results file starts with a header line")
        doubled = sorted({name for name in header if header.count(name) > 1})
        lacking = [name for name in required if name not in header]
        if doubled or lacking:
            raise ValueError(f"{path}: " + ("; ".join(
                ([f"the header repeats {doubled}"] if doubled else [])
                + ([f"the header lacks the columns {lacking}"] if lacking else [])))
                + f" (a file of this kind has {', '.join(required)})")
        # the columns to check, from the header once (every row has its fields: checked first)
        numbers = [(name, int if name in _INTS else float) for name in _FLOATS + _INTS if name in header]
        pairs = [name for name in _PAIRS if f"{name}_mean" in header and f"{name}_se" in header]
        rows, seen = [], {}
        for row in reader:
            line = reader.line_num
            if None in row or None in row.values():
                got = len(row) - (None in row) + len(row.get(None, ())) - sum(v is None for v in row.values())
                raise ValueError(f"{path}, line {line}: {got} fields, the header has {len(header)}")
            for name, kind in numbers:
                row[name] = _number(path, line, name, row[name], kind)
            n = row.get("n_seeds", row.get("episodes"))  # what a standard error is over: seeds, or episodes
            for name in pairs:
                mean, se = row[f"{name}_mean"], row[f"{name}_se"]
                if se < 0 or (math.isnan(mean) and not math.isnan(se)) or (
                        math.isnan(se) and not math.isnan(mean) and not (isinstance(n, int) and n < 2)):
                    raise ValueError(f"{path}, line {line}: {name}_se = {se} with {name}_mean = {mean}; a "
                                     "standard error is >= 0, and missing exactly where its mean is")
            if "delta" in row:
                _check_delta(row["delta"], f"{path}, line {line}, column delta")
            if row.get("final_returns"):
                row["final_returns"] = [_number(path, line, "final_returns", v, float)
                                        for v in row["final_returns"].split()]
            for name in ("seeds", "final_returns"):
                values = row.get(name)
                count = len(values.split() if isinstance(values, str) else values) if values else 0
                if summary and values and count != n:
                    raise ValueError(f"{path}, line {line}: {count} {name} for n_seeds = {n}")
            if key:
                ident = tuple(row[k] for k in key)
                if ident in seen:
                    raise ValueError(f"{path}, line {line} repeats line {seen[ident]} "
                                     f"({', '.join(f'{k}={v}' for k, v in zip(key, ident))})")
                seen[ident] = line
            rows.append(row)
    except csv.Error as error:  # a field over the csv module's limit, a stray quote
        raise ValueError(f"{path}, after line {reader.line_num}: not a readable CSV ({error})") from None
    return rows


def write_csv(target: Path, fields, rows) -> None:
    """Write ``rows`` (dicts of ``fields``) as the whole CSV file ``target``, atomically."""
    with atomic_write(target, newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)



def append_csv(path: Path, fields, rows) -> None:
    """Append ``rows`` (dicts of ``fields``) to the CSV file ``path``, with the header first where the file is new
    (never through a link: :func:`minirt.checks.open_append`)."""
    with open_append(path, "CSV file of a run", newline="") as (f, new):
        writer = csv.DictWriter(f, fieldnames=fields)
        if new:
            writer.writeheader()
        writer.writerows(rows)
        f.flush()


# ------------------------------------------------------------------ one run's record
def read_provenance(run_dir) -> dict:
    """A run's :data:`PROVENANCE` (a JSON object, read by :func:`minirt.checks.read_json`: a regular file, not a
    link, of bounded size, no key twice), or a ``ValueError`` naming the file."""
    return read_json(Path(run_dir) / PROVENANCE, "run's provenance.json")


def is_finished(run_dir) -> bool:
    """Whether the run in ``run_dir`` ran to its end (its provenance says so)."""
    return os.path.lexists(Path(run_dir) / PROVENANCE) and read_provenance(run_dir).get("finished") is True


def has_checkpoint(run_dir) -> bool:
    """Whether ``run_dir`` holds a checkpoint to resume from (:data:`CHECKPOINTS`)."""
    return any(os.path.lexists(Path(run_dir) / name) for name in CHECKPOINTS)


def logged_steps(run_dir) -> int:
    """The agent steps of the last row of a run's :data:`METRICS` (0 where it has none)."""
    path = Path(run_dir) / METRICS
    if not os.path.lexists(path):
        return 0
    # not read_csv: a status needs only the last row's first field, of a file a running job may be appending to
    text = read_file(path, MAX_RESULTS_BYTES, "run's metrics.csv").decode("utf-8", errors="replace")
    try:
        header, *rows = [row for row in csv.reader(io.StringIO(text, newline="")) if row] or [[]]
    except csv.Error as err:
        raise ValueError(f"{path}: not a readable CSV ({err})") from None
    rows = [row for row in rows if len(row) == len(header)]  # not a last row cut off while it was written
    if not rows:
        return 0
    if "agent_steps" not in header:
        raise ValueError(f"{path}: no agent_steps column; not a metrics file of minirt")
    value = rows[-1][header.index("agent_steps")]
    if not re.fullmatch(r"[0-9]{1,15}", value):
        raise ValueError(f"{path}: agent_steps {value[:40]!r} in its last row is not a count of steps")
    return int(value)


def read_episodes(run_dir) -> list[tuple[int, float]]:
    """``(env_steps, return)`` of each episode in a run's :data:`EPISODES`, in order (:func:`read_csv`)."""
    return [(row["env_steps"], row["return"]) for row in read_csv(Path(run_dir) / EPISODES, ("env_steps", "return"))]


def read_eval(run_dir) -> list[dict]:
    """The evaluations of one run (:data:`EVALS`), numbers as numbers; ``policy`` is one of
    :data:`minirt.rl.common.EVAL_POLICIES`."""
    rows = read_csv(Path(run_dir) / EVALS, EVAL_COLUMNS)
    for row in rows:
        row["policy"] = row.get("policy") or "deterministic"  # eval.csv before the column: deterministic only
    return rows


def final_return(run_dir, fraction: float = 0.1, episodes=None) -> float:
    """Mean return of the episodes that ended in the last ``fraction`` of the run's env steps. ``episodes``:
    the run's :func:`read_episodes`, where the caller has read them already."""
    rows = read_episodes(run_dir) if episodes is None else episodes
    if not rows:
        return float("nan")
    total = read_provenance(run_dir).get("env_steps") or rows[-1][0]
    tail = [ret for steps, ret in rows if steps >= (1 - fraction) * total]
    return float(np.mean(tail)) if tail else rows[-1][1]


def final_eval(run_dir, policy: str = "deterministic", evals=None) -> tuple[float, int, float]:
    """The last evaluation of a run with ``policy`` (mean return, episodes, mean episode length), or
    (nan, 0, nan) if it has none. ``evals``: the run's :func:`read_eval`, where the caller has read it already."""
    if evals is None:
        evals = read_eval(run_dir) if (Path(run_dir) / EVALS).exists() else []
    rows = evals
    rows = [r for r in rows if r["policy"] == policy]
    if not rows:
        return float("nan"), 0, float("nan")
    return rows[-1]["return_mean"], rows[-1]["episodes"], rows[-1]["length_mean"]


def binned_returns(run_dir, total_env_steps: float, bins: int = CURVE_BINS, episodes=None) -> np.ndarray:
    """Mean return of the episodes ending in each of ``bins`` equal spans of env steps (nan if none).
    ``episodes`` as in :func:`final_return`."""
    rows = np.array(read_episodes(run_dir) if episodes is None else episodes, dtype=float).reshape(-1, 2)
    which = np.minimum((rows[:, 0] / total_env_steps * bins).astype(int), bins - 1)
    return np.array([rows[which == b, 1].mean() if (which == b).any() else np.nan for b in range(bins)])


def run_commits(prov: dict) -> list[str]:
    """The minirt commits a run's provenance names: the one it started on, then any it was resumed on."""
    return [prov.get("minirt_commit", "?")] + [r.get("minirt_commit", "?") for r in prov.get("resumed", [])]



def _records(rows, fields, where: str, required=()) -> list:
    """A checkpoint's books (``rows``: plain data, :func:`minirt.plain.from_plain`), checked: a list of
    dicts whose keys are among ``fields`` and include ``required``, or (``fields`` a count) of lists of that
    many; every value a number (or, in an evaluation, its policy's name)."""
    rows = from_plain(rows, where=where)
    if not isinstance(rows, list):
        raise ValueError(f"{where}: a list was expected; got {type(rows).__name__}; restart the run (--overwrite)")
    for i, row in enumerate(rows):
        if isinstance(fields, int):
            ok = isinstance(row, (list, tuple)) and len(row) == fields
            values = row if ok else ()
        else:
            ok = isinstance(row, dict) and set(required) <= set(row) <= set(fields)
            values = [v for k, v in row.items() if k != "policy"] if ok else ()
            ok = ok and row.get("policy", "deterministic") in ("deterministic", "sampled")
        if not ok or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            raise ValueError(f"{where}[{i}]: {shown(row)} is not a row minirt keeps; restart the run (--overwrite)")
    return rows


def episode_rows(episodes):
    """``(env_steps, return, length)`` of each episode as rows of :data:`EPISODE_FIELDS`."""
    return [{"env_steps": e, "return": r, "length": ln} for e, r, ln in episodes]


# ------------------------------------------------------------------ checkpoints
#: The start of a checkpoint's first line; the SHA-256 of the rest follows.
CHECKPOINT_MAGIC = b"minirt checkpoint v2 sha256 "
_OLD_MAGIC = b"minirt checkpoint sha256 "  # before checkpoints held plain data only: never loaded
MAX_CHECKPOINT_BYTES = 8 * 2**30
"""The largest checkpoint read (SAC's default million-step replay buffer of Humanoid's 376-dimensional
observation is about 3 GB; the paper's MuJoCo tasks need far less)."""
#: What every checkpoint holds (:meth:`RunFiles.save`), besides the modules' and the loop's own entries.
CHECKPOINT_KEYS = ("config", "rows", "episodes", "evals", "torch_rng", "gen", "numpy_rng", "books", "loop")


def write_checkpoint(path: Path, contents: dict) -> None:
    """Write ``contents`` as the checkpoint ``path``, atomically: the line :data:`CHECKPOINT_MAGIC` + the
    SHA-256 of the payload, then the payload (``torch.save`` of :func:`minirt.plain.to_plain` of ``contents``:
    tensors and plain data only). A checkpoint already at ``path`` becomes :data:`PREVIOUS_CHECKPOINT`
    beside it, the last good one kept."""
    import torch

    buf = io.BytesIO()
    torch.save(to_plain(contents), buf)
    payload = buf.getvalue()
    with atomic_write(path, "wb") as f:
        f.write(CHECKPOINT_MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload)
        if os.path.lexists(path):  # the last good one stays, as the previous checkpoint
            os.replace(path, path.with_name(PREVIOUS_CHECKPOINT))


def read_checkpoint(path: Path) -> dict:
    """A checkpoint written by :func:`write_checkpoint`, its checksum verified, or a ``ValueError`` in one line
    that says what can be done: a damaged, truncated or foreign file, a link or not a regular file, one over
    :data:`MAX_CHECKPOINT_BYTES`, one holding anything but tensors and plain data.

    The payload is read by ``torch.load(weights_only=True)`` with torch's own allow-list and nothing added,
    so reading it rebuilds no class and calls no function a file names (the checksum is one the file carries
    itself: it finds damage, it proves nothing about who wrote the file). Before that, each record of the
    payload's zip archive must be stored, not compressed (a small file cannot expand into a large one); after,
    no tensor may claim more elements than its storage holds (:func:`minirt.plain.check_tensors`). What
    the contents mean to a run is checked as the run restores them (:meth:`minirt.rl.common.RunLoop.resuming`)."""
    path = Path(path)
    remedy = (f"restart the run (--overwrite), or resume from the previous checkpoint "
              f"({path.with_name(PREVIOUS_CHECKPOINT)}, if there is one: move it onto {path.name})")
    try:
        data = read_file(path, MAX_CHECKPOINT_BYTES, "checkpoint")
    except ValueError as err:
        raise ValueError(f"{err}; {remedy}") from None
    head, _, payload = data.partition(b"\n")
    if head.startswith(_OLD_MAGIC):
        raise ValueError(f"{path} was made by an older minirt, whose checkpoints could name classes to rebuild; "
                         "it is not loaded: restart the run (--overwrite)")
    digest = head[len(CHECKPOINT_MAGIC):].decode(errors="replace")
    if not head.startswith(CHECKPOINT_MAGIC) or len(digest) != 64:
        raise ValueError(f"{path} is not a minirt checkpoint; {remedy}")
    if hashlib.sha256(payload).hexdigest() != digest:
        raise ValueError(f"the checkpoint {path} is damaged (its checksum does not match); {remedy}")
    del data
    import pickle
    import zipfile

    import torch

    foreign = f"{path} was not loaded: it is no minirt checkpoint"
    try:
        with zipfile.ZipFile(io.BytesIO(payload)) as archive:
            records = archive.infolist()
    except (zipfile.BadZipFile, ValueError, OSError) as err:
        raise ValueError(f"{foreign} (not a torch archive: {str(err)[:80]}); restart the run (--overwrite)") from None
    packed = [r.filename for r in records if r.compress_type != zipfile.ZIP_STORED or r.file_size > len(payload)]
    if packed:
        raise ValueError(f"{foreign} (its record {packed[0][:60]!r} is compressed; torch.save stores records as "
                         "they are); restart the run (--overwrite)")
    try:
        contents = torch.load(io.BytesIO(payload), weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, KeyError, TypeError) as err:
        lines = [line.strip() for line in str(err).splitlines() if line.strip()]
        told = [line for line in lines if re.search(r"(?i)unsupported|unrecognized|can only|not allowed|blocked", line)]
        what = " ".join((told or lines or ["an object no checkpoint holds"])[0].split())[:120]
        raise ValueError(f"{foreign} ({what}); restart the run (--overwrite)") from None
    if not isinstance(contents, dict):
        raise ValueError(f"{foreign} (it holds a {type(contents).__name__}, not a dict); restart the run (--overwrite)")
    missing = [key for key in CHECKPOINT_KEYS if key not in contents]
    if missing:
        raise ValueError(f"{foreign} (it lacks {', '.join(missing)}); restart the run (--overwrite)")
    try:
        check_tensors(contents, str(path))
    except ValueError as err:
        raise ValueError(f"{foreign}: {err}; restart the run (--overwrite)") from None
    return contents


# ------------------------------------------------------------------ the lock and the writer
_HELD: dict[str, object] = {}  # run folders this process holds: resolved path -> open lock file


def hold_folder(out: Path) -> None:
    """Take the run folder ``out`` for this process: an exclusive lock on ``out/.lock`` (with the
    process id in it), which the system frees when the process ends, however it ends.

    Raises ``ValueError`` if another process holds it: two processes writing one run would
    interleave its files (as a sweep job left running after its sweep was killed would, beside
    the same run resumed by a new sweep). A folder this process already holds (a sweep's job
    takes it before it trains; an earlier run stopped with an error) stays held. Does nothing
    where ``fcntl`` is missing."""
    if fcntl is None:
        return
    key = str(out.resolve())
    if key in _HELD:
        return
    f = _open_lock(out, os.O_RDWR | os.O_CREAT)
    if not _locked(f):
        pid = _holder_pid(f)
        f.close()
        by = f"another process (pid {pid})" if pid else "another process"
        raise ValueError(f"out {out} is in use by {by}: let it end or stop it, then resume")
    f.seek(0)
    f.truncate()
    f.write(f"{os.getpid()}\n")
    f.flush()
    _HELD[key] = f


def folder_holder(out: Path) -> int | None:
    """The process id holding the run folder ``out`` (:func:`hold_folder`), or None if none does
    (or ``fcntl`` is missing)."""
    if fcntl is None or not (out / LOCK).exists():
        return None
    try:
        f = _open_lock(out, os.O_RDONLY)
    except ValueError:  # not minirt's lock (a link, a FIFO): no run of minirt holds it
        return None
    with f:
        if not _locked(f):
            return _holder_pid(f)
        fcntl.flock(f, fcntl.LOCK_UN)
        return None


def _open_lock(out: Path, flags: int):
    """The lock file of ``out``, opened as a text file (:func:`minirt.checks.open_regular`: never through a
    link, a regular file only)."""
    return os.fdopen(open_regular(out / LOCK, flags, "lock file of a run"), "r+" if flags & os.O_RDWR else "r")


def _locked(f) -> bool:
    """Take the lock on the open file ``f`` without waiting; False if another process has it."""
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True


def _holder_pid(f) -> int | None:
    """The process id :func:`hold_folder` wrote into the lock file ``f`` (None if unreadable)."""
    f.seek(0)
    text = f.read().strip()
    return int(text) if text.isdigit() else None


def release_folder(out: Path) -> None:
    """Free a run folder :func:`hold_folder` took in this process (nothing if it holds none)."""
    f = _HELD.pop(str(Path(out).resolve()), None)
    if f is not None:
        f.close()


class RunFiles:
    """The files of one run in ``out`` (or nothing at all when ``out`` is None)."""

    def __init__(self, out, cfg, algo: str, metric_fields, tensorboard: bool = False, overwrite: bool = False,
                 resume: bool = False, command: str | None = None, origin: dict | None = None):
        self.out = Path(out) if out is not None else None
        if self.out is not None and self.out.exists() and not self.out.is_dir():
            raise ValueError(f"out must be a folder; {self.out} is a file")
        if self.out is not None:
            check_writable(self.out, "out")
        if resume and (self.out is None or not self.out.exists()):
            raise ValueError(f"--resume given but there is no run in {self.out} (no such folder)")
        self.cfg, self.algo, self.metric_fields, self.overwrite = cfg, algo, metric_fields, overwrite
        # what the provenance records: the command that runs this config again, and where the run comes from
        self.command, self.origin = command, dict(origin or {})
        self.config = dataclasses.asdict(cfg)
        self.writer = None
        if self.out is not None:
            try:
                self.out.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise ValueError(f"out {self.out}: cannot make the folder ({err.strerror or err})") from None
            hold_folder(self.out)
        if tensorboard:
            if self.out is None:
                raise ValueError("tensorboard=True needs an output folder (out / --out)")
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError as err:
                raise ValueError("tensorboard=True needs the tensorboard package: pip install tensorboard") from err
            if (self.out / TENSORBOARD).is_symlink():  # a handed-over folder must not send the events elsewhere
                raise ValueError(f"{self.out / TENSORBOARD} is a symbolic link; TensorBoard's events are written "
                                 "only into a folder of the run's own")
            self.writer = SummaryWriter(log_dir=str(self.out / TENSORBOARD))

    @property
    def checkpoint(self) -> Path | None:
        return self.out / CHECKPOINT if self.out is not None else None

    @property
    def previous_checkpoint(self) -> Path | None:
        """The checkpoint before the last one, kept in case the last one is damaged."""
        return self.out / PREVIOUS_CHECKPOINT if self.out is not None else None

    def start(self) -> None:
        """A fresh run: clear old metrics, write the provenance. Refuses a folder that holds a run
        unless ``overwrite``: nothing is replaced that the user did not ask to replace."""
        if self.out is None:
            return
        held = [n for n in (PROVENANCE, METRICS, *CHECKPOINTS)
                if (self.out / n).exists()]
        if held and not self.overwrite:
            raise ValueError(f"out {self.out} already holds a run ({', '.join(held)}): resume it (resume=True, "
                             "--resume), replace it (overwrite=True, --overwrite), or choose another folder")
        for name in (METRICS, EPISODES, EVALS, *CHECKPOINTS):
            (self.out / name).unlink(missing_ok=True)  # nothing of the replaced run to resume from
        remove_stale_temps(self.out)
        origin = dict(self.origin)
        write_json(self.out / PROVENANCE, record(command=self.command, algo=self.algo, config=self.config,
                                                 seed=self.cfg.seed, out=str(origin.pop("out", self.out)), **origin))

    def load(self) -> dict:
        """The checkpoint to resume from; metrics and evaluations written after it are dropped
        (they run again). The provenance gains a ``resumed`` entry (command, minirt commit, and
        the agent step it goes on from), so a run that spans two checkouts names both."""
        if self.checkpoint is None or not (self.checkpoint.exists() or self.previous_checkpoint.exists()):
            raise ValueError(f"--resume given but there is no checkpoint in {self.out}")
        remove_stale_temps(self.out)  # half-written files of a killed run (a checkpoint can be large)
        # cut off between keeping the previous checkpoint and writing the new one: go on from the previous
        path = self.checkpoint if os.path.lexists(self.checkpoint) else self.previous_checkpoint
        ck = read_checkpoint(path)
        if not isinstance(ck["config"], dict):
            raise ValueError(f"{path}: its config is a {type(ck['config']).__name__}, not a run's config; restart "
                             "the run (--overwrite)")
        if ck["config"] != self.config:
            changed = sorted(k for k in set(ck["config"]) | set(self.config) if ck["config"].get(k) != self.config.get(k))
            def brief(value) -> str:
                text = repr(value)
                return text if len(text) <= 30 else text[:27] + "..."

            shown = ", ".join(f"{k}={brief(ck['config'].get(k))} there, {brief(self.config.get(k))} here"
                              for k in changed[:3])
            more = f" and {len(changed) - 3} more" if len(changed) > 3 else ""
            raise ValueError(f"the checkpoint was made with a different config ({shown}{more}); resume with the "
                             "same flags (and the same --algo)")
        ck["rows"] = _records(ck["rows"], self.metric_fields, f"{path}: rows", required=self.metric_fields)
        ck["evals"] = _records(ck["evals"], EVAL_FIELDS, f"{path}: evals", required=EVAL_COLUMNS)
        ck["episodes"] = [tuple(e) for e in _records(ck["episodes"], 3, f"{path}: episodes")]
        for name, fields, rows in ((METRICS, self.metric_fields, ck["rows"]),
                                   (EPISODES, EPISODE_FIELDS, episode_rows(ck["episodes"])),
                                   (EVALS, EVAL_FIELDS, ck.get("evals", []))):
            (self.out / name).unlink(missing_ok=True)
            append_csv(self.out / name, fields, rows)
        path = self.out / PROVENANCE
        if os.path.lexists(path):
            prov = read_provenance(self.out)
            if not isinstance(prov.get("resumed", []), list):
                raise ValueError(f"{path}: its 'resumed' is not a list; not a provenance minirt wrote")
            prov.setdefault("resumed", []).append({
                "command": f"{self.command} --resume" if self.command else command_line(), "minirt_commit": git_commit(),
                "agent_steps": int(ck["rows"][-1]["agent_steps"]) if ck["rows"] else 0})
            write_json(path, prov)
        return ck

    def save(self, rows, episodes, evals, **contents) -> None:
        """Write a checkpoint atomically."""
        if self.checkpoint is None:
            return
        write_checkpoint(self.checkpoint, dict(config=self.config, rows=rows, episodes=episodes, evals=evals,
                                               **contents))

    def log(self, row, new_episodes) -> None:
        """Append one metrics row and the episodes that ended since the last one."""
        if self.out is None:
            return
        append_csv(self.out / METRICS, self.metric_fields, [row])
        append_csv(self.out / EPISODES, EPISODE_FIELDS, episode_rows(new_episodes))
        if self.writer is not None:
            step = int(row["agent_steps"])
            for key, value in row.items():
                if key != "agent_steps" and isinstance(value, (int, float)) and value == value:
                    self.writer.add_scalar(f"train/{key}", value, step)
            for env_steps, ret, _ in new_episodes:
                self.writer.add_scalar("episode/return", ret, int(env_steps))
            self.writer.flush()

    def log_eval(self, row) -> None:
        """Append one evaluation row (:data:`EVAL_FIELDS`)."""
        if self.out is not None:
            append_csv(self.out / EVALS, EVAL_FIELDS, [row])
        if self.writer is not None:
            tag = "eval/return_mean" + ("" if row.get("policy", "deterministic") == "deterministic" else "_sampled")
            self.writer.add_scalar(tag, row["return_mean"], int(row["agent_steps"]))
            self.writer.flush()

    def finish(self, wall_time_s: float, steps: int, env_steps: int) -> None:
        """Mark the run finished in its provenance, with its steps and wall time."""
        if self.out is None:
            return
        path = self.out / PROVENANCE
        prov = read_provenance(self.out)
        prov["wall_time_s"] = prov.get("wall_time_s", 0.0) + wall_time_s
        prov.update(steps=steps, env_steps=env_steps, finished=True)
        write_json(path, prov)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        if self.out is not None:
            release_folder(self.out)


