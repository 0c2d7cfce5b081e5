"""Grids of training runs through submitit, and their aggregation into ``results/``.

A sweep file (YAML) names a base config and a grid::

    name: minigrid_small
    algo: ppo
    base: {total_steps: 100000}
    grid:
      env_id: [MiniGrid-Empty-Random-5x5-v0]
      variant:                       # named architectures: overrides of the base config
        PPO: {agent: instantaneous}
        CNN w/ skip: {skip: proj-to-action-res}
      delta: ["1"]
      seed: [0, 1, 2]

The same content as a dict works wherever a file does (``run_sweep(spec)``, ``expand(load_sweep(spec))``).
``python -m minirt sweep configs/minigrid_small.yaml`` runs every combination through
submitit: its local executor on this machine (at most ``--max-parallel`` runs at once,
default: all cores), or SLURM with ``--executor slurm --partition NAME``. Each run writes to
``runs/<name>/<run>/`` and resumes from its checkpoint if it was cut off; finished runs are
skipped. Ctrl-C or SIGTERM stops the sweep and its local jobs with it, and a run folder is
refused to a second process while one trains in it. Runs start seed by seed (seed 0 of every
variant first), so a sweep that is cut off leaves every variant with the same number of seeds;
``--only env_id=MinAtar/Breakout-v0`` (or ``variant=``, ``delta=``, ``seed=``) runs part of the
grid, and ``--status`` lists where each run stands (archived, finished, partial, not started)
without running anything.

Each finished run's record (``provenance.json``, ``metrics.csv``, ``episodes.csv``,
``eval.csv``; not its checkpoint) is copied to ``results/runs/<name>/<run>/``, the archive
that is committed with the results: a sweep too long for one machine session is finished
over several, and the summaries can always be recomputed from it. Then :func:`aggregate`
writes ``results/<name>.csv`` (atomically): per env, variant and delta, the mean and standard
error over seeds of the final-10% return and of the last evaluation (of the deterministic policy,
and of the sampled one where the runs have it), with the command,
steps, seeds, minirt commit and wall time on every row, and ``results/<name>_curves.csv``
with the learning curves. It refuses to write a summary with fewer seeds than the stored one.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import itertools
import math
import os
import re
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from .checks import atomic_write, check_writable, read_file, shown, write_json
from .compare import mean_se
from .runs import (CURVE_BINS, CURVE_FIELDS, EVALS, MAX_RESULTS_BYTES, PROVENANCE, RECORD_FILES, SUMMARY_FIELDS,
                   binned_returns,
                   final_eval, final_return, has_checkpoint, is_finished, logged_steps, read_csv, read_episodes,
                   read_eval, read_provenance, run_commits, write_csv)
from .rl import ALGOS, algorithm

FILTER_KEYS = ("env_id", "variant", "delta", "seed")


@dataclasses.dataclass
class Run:
    """One point of the grid."""
    name: str
    env_id: str
    variant: str
    delta: str
    seed: int
    config: object


SPEC_KEYS = ("name", "algo", "base", "grid")
GRID_KEYS = ("env_id", "variant", "delta", "seed")
#: The largest sweep file read, in bytes, and the most runs a grid may hold. A sweep is a few tens
#: of runs; a grid of a million is a typo (or an attack), refused before anything expands it.
MAX_SWEEP_BYTES = 1_000_000
MAX_RUNS = 10_000


class _StrictLoader(yaml.SafeLoader):
    """YAML's safe loader without aliases (``&a``/``*a``: a few hundred bytes of nested aliases expand
    to gigabytes) and without duplicate keys (the last would win, silently)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.constructor.ConstructorError(None, None, "aliases (*name) are not allowed in a sweep file",
                                                    event.start_mark)
        event = self.peek_event()
        if getattr(event, "anchor", None) is not None:
            raise yaml.constructor.ConstructorError(None, None, "anchors (&name) are not allowed in a sweep file",
                                                    event.start_mark)
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:  # an unhashable key: the base class says so
                duplicate = False
            if duplicate:
                raise yaml.constructor.ConstructorError(None, None, f"the key {key!r} appears twice",
                                                        key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


def _known_keys(mapping: dict, known, path, prefix: str) -> None:
    """Refuse a key that is not one of ``known``, naming the nearest (a typo must not run a default)."""
    import difflib

    for key in mapping:
        if key not in known:
            near = difflib.get_close_matches(str(key), known, n=1, cutoff=0.5)
            hint = f"did you mean {prefix}{near[0]}?" if near else f"the keys are {', '.join(prefix + k for k in known)}"
            raise ValueError(f"{path}: unknown key {prefix}{key}; {hint}")


def load_sweep(path) -> dict:
    """Read and check a sweep: a YAML file's path, or the same content as a dict (e.g. built in a
    notebook; a copy is checked and returned)."""
    if isinstance(path, dict):
        spec, path = copy.deepcopy(path), "the sweep"
    else:
        if not os.path.lexists(path):
            raise ValueError(f"no sweep file at {path} (the sweep files are in configs/)")
        data = read_file(path, MAX_SWEEP_BYTES, "sweep file")
        try:
            spec = yaml.load(data.decode("utf-8"), Loader=_StrictLoader)
        except UnicodeDecodeError:
            raise ValueError(f"{path} is not a text file (not UTF-8)") from None
        except yaml.YAMLError as err:
            raise ValueError(f"{path} is not valid YAML: {' '.join(str(err).split())[:300]}") from None
        except RecursionError:
            raise ValueError(f"{path}: nested too deeply to be a sweep file") from None
    if not isinstance(spec, dict) or "name" not in spec or "grid" not in spec:
        raise ValueError(f"{path}: a sweep file needs 'name' and 'grid'")
    _known_keys(spec, SPEC_KEYS, path, "")
    if not isinstance(spec["grid"], dict):
        raise ValueError(f"{path}: grid must be a mapping of {', '.join(GRID_KEYS)}; got {type(spec['grid']).__name__}")
    _known_keys(spec["grid"], GRID_KEYS, path, "grid.")
    for key in ("base",):
        if spec.get(key) is not None and not isinstance(spec[key], dict):
            raise ValueError(f"{path}: {key} must be a mapping of config settings; got {spec[key]!r}")
    variants = spec["grid"].get("variant")
    if variants is not None and not (isinstance(variants, dict)
                                     and all(v is None or isinstance(v, dict) for v in variants.values())):
        raise ValueError(f"{path}: grid.variant must map each variant's name to its config settings")
    settings = [("base", spec.get("base") or {})] + [(f"grid.variant[{shown(name)}]", values or {})
                                                     for name, values in (variants or {}).items()]
    for where, values in settings:
        fixed = [key for key in GRID_KEYS if key in values]
        if fixed:  # the grid sets them for every run: a value here would be overridden without a word
            raise ValueError(f"{path}: {where} sets {fixed[0]}, which the grid sets for every run; list it in "
                             f"grid.{fixed[0]} instead")
    if not (isinstance(spec["name"], str) and re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}", spec["name"])):
        raise ValueError(f"{path}: name must start with a letter or digit and use letters, digits, '_', '.', '-' "
                         f"only (at most 100; it names the folders runs/<name> and results/runs/<name>); "
                         f"got {shown(spec['name'])}")
    algo = spec.get("algo", "ppo")
    if algo not in ALGOS:
        raise ValueError(f"{path}: algo must be one of {sorted(ALGOS)}; got {algo!r}")
    grid = spec["grid"]
    for key in ("env_id", "seed", "delta"):
        if key in grid and not isinstance(grid[key], list):
            raise ValueError(f"{path}: grid.{key} must be a list, e.g. [{grid[key]!r}]; got {grid[key]!r}")
    for key in ("env_id", "seed"):
        if not grid.get(key):
            raise ValueError(f"{path}: grid.{key} must list at least one value")
    seeds = grid["seed"]
    bad = [s for s in seeds if type(s) is not int or s < 0]  # not bool, float or text: 1.7 and '1' would alias seed 1
    if bad:
        raise ValueError(f"{path}: grid.seed must list non-negative integers; got {bad[0]!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{path}: grid.seed lists {sorted(s for s in set(seeds) if seeds.count(s) > 1)[0]} twice")
    bad = [e for e in grid["env_id"] if not isinstance(e, str)]
    if bad:
        raise ValueError(f"{path}: grid.env_id must list env ids (text); got {bad[0]!r}")
    size = math.prod(len(grid.get(key) or [None]) for key in ("env_id", "variant", "delta", "seed"))
    if size > MAX_RUNS:
        raise ValueError(f"{path}: the grid holds {size:,} runs; a sweep may hold at most {MAX_RUNS:,}")
    return spec


def expand(spec: dict) -> list[Run]:
    """Every run of the grid, with its full config (checked before anything starts)."""
    config_cls = algorithm(spec.get("algo", "ppo")).Config
    names = {f.name for f in dataclasses.fields(config_cls)}
    grid = spec["grid"]
    variants = grid.get("variant") or {"default": {}}
    deltas = [str(d) for d in grid.get("delta", ["1"])]
    runs = []
    for env_id, (variant, overrides), delta, seed in itertools.product(grid["env_id"], variants.items(),
                                                                      deltas, grid["seed"]):
        values = {**(spec.get("base") or {}), **(overrides or {}), "env_id": env_id, "delta": delta, "seed": int(seed)}
        unknown = set(values) - names
        if unknown:
            raise ValueError(f"unknown config keys {sorted(unknown)} in variant {variant!r}")
        for key in ("channels", "strides"):
            if key in values:
                values[key] = tuple(values[key])
        config = config_cls(**values)  # checked as it is made
        slug = re.sub(r"[^A-Za-z0-9]+", "-", f"{env_id}_{variant}_d{delta}").strip("-").lower()
        runs.append(Run(f"{slug}_s{seed}", env_id, variant, delta, int(seed), config))
    first: dict[str, Run] = {}
    for run in runs:  # two grid points in one folder would train once and report the one's numbers for both
        other = first.setdefault(run.name, run)
        if other is not run:
            raise ValueError(f"the grid points ({other.env_id}, {shown(other.variant)}, {other.delta}) and "
                             f"({run.env_id}, {shown(run.variant)}, {run.delta}) share the run folder {run.name}; "
                             "give them names (variant, env id, delta) that differ in more than case and punctuation")
    return runs


def parse_only(items) -> dict:
    """``["env_id=MinAtar/Breakout-v0", "seed=0"]`` -> ``{"env_id": {"MinAtar/Breakout-v0"}, "seed": {"0"}}``."""
    only: dict[str, set] = {}
    for item in items or ():
        key, sep, value = str(item).partition("=")
        if not sep or key not in FILTER_KEYS or not value:
            raise ValueError(f"only must be KEY=VALUE with KEY one of {FILTER_KEYS}; got {item!r}")
        only.setdefault(key, set()).add(value)
    return only


def select(runs: list[Run], only: dict) -> list[Run]:
    """The runs matching every key of ``only`` (see :func:`parse_only`); an empty match is an error."""
    chosen = [r for r in runs if all(str(getattr(r, key)) in values for key, values in only.items())]
    if only and not chosen:
        known = {key: sorted({str(getattr(r, key)) for r in runs}) for key in only}
        raise ValueError(f"only={only} matches no run of the grid; the grid has {known}")
    return chosen


def run_folder(folder: Path) -> Path:
    """``folder``, a run's folder in a sweep's runs folder or archive, if it is a folder or not there yet;
    a ``ValueError`` if it is a link or a file (a runs folder handed over could point a run anywhere)."""
    folder = Path(folder)
    if folder.is_symlink() or (os.path.lexists(folder) and not folder.is_dir()):
        raise ValueError(f"{folder} is {'a symbolic link' if folder.is_symlink() else 'a file'}; a run of a sweep "
                         "is a folder of its own")
    return folder


def _record(run_dir: Path, name: str) -> bytes:
    """One record file of a run (:data:`minirt.runs.RECORD_FILES`), read by :func:`minirt.checks.read_file`."""
    return read_file(run_dir / name, MAX_RESULTS_BYTES, f"run's {name}")


def _records(run_dir: Path) -> dict[str, bytes]:
    """The record files ``run_dir`` holds, by name (:func:`_record`)."""
    return {name: _record(run_dir, name) for name in RECORD_FILES if os.path.lexists(run_dir / name)}


def _same_record(run_dir: Path, target: Path, records: dict | None = None) -> bool:
    """Whether ``target`` holds every record file of ``run_dir`` (``records``, where the caller has read
    them already), byte for byte."""
    if not run_folder(target).exists():
        return False
    records = _records(run_dir) if records is None else records
    return all(os.path.lexists(target / n) and _record(target, n) == data for n, data in records.items())


def archive_run(run_dir: Path, target: Path) -> bool:
    """Copy a finished run's record files (:data:`minirt.runs.RECORD_FILES`, no checkpoint) to ``target``.

    Each is read by the one checked reader (a regular file, not a link, of bounded size) and written anew;
    the copy is made in a temporary folder and renamed into place, so the archive never holds half a run.
    Returns whether anything was copied (False: not finished, or already there).
    """
    run_dir, target = run_folder(run_dir), run_folder(target)
    if not is_finished(run_dir):
        return False
    records = _records(run_dir)  # read once: compared with the archive, then copied
    if _same_record(run_dir, target, records):
        return False
    tmp = run_folder(target.with_name(target.name + ".tmp"))
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name, data in records.items():
        with atomic_write(tmp / name, "wb") as f:
            f.write(data)
    if target.exists():
        shutil.rmtree(target)
    tmp.rename(target)
    return True


#: The states :func:`status` reports, from done to not begun.
STATES = ("archived", "finished", "partial", "not started")


def run_state(run_dir: Path, archived: Path) -> str:
    """Where one run stands (one of :data:`STATES`), by the rule :func:`run_sweep` acts on.

    ``run_dir`` is the run's folder in ``runs_dir``, ``archived`` its place in the archive. A
    copy in ``run_dir`` decides: finished there is "archived" if the archive holds the same
    record files, else "finished" (``aggregate`` archives it); begun and not finished is
    "partial" (a sweep resumes it, whatever the archive holds). Without a copy in
    ``run_dir``, a finished run in the archive is "archived".
    """
    if os.path.lexists(run_folder(run_dir) / PROVENANCE):
        if not is_finished(run_dir):
            return "partial"
        return "archived" if is_finished(archived) and _same_record(run_dir, archived) else "finished"
    return "archived" if is_finished(archived) else "not started"


def status(path, runs_dir="runs", results_dir="results", only=()) -> list[dict]:
    """Where every run of the sweep file stands (those matching ``only``), without running anything.

    One dict per run: ``name``, ``state`` (one of :data:`STATES`: in the archive; finished in
    ``runs_dir`` but not archived yet; begun, with ``checkpoint`` telling whether it can
    resume; not begun), ``logged_steps`` (agent steps of its last metrics row) and
    ``total_steps``. A resumed run restarts from its last checkpoint, which may lie before
    its last logged row.
    """
    spec = load_sweep(path)
    archive = Path(results_dir) / "runs" / spec["name"]
    root = Path(runs_dir) / spec["name"]
    rows = []
    for run in select(expand(spec), parse_only(only)):
        run_dir = root / run.name
        state = run_state(run_dir, archive / run.name)
        where = {"archived": archive / run.name, "not started": None}.get(state, run_dir)
        rows.append(dict(name=run.name, state=state, logged_steps=logged_steps(where) if where is not None else 0,
                         total_steps=run.config.total_steps, checkpoint=has_checkpoint(run_dir)))
    return rows


STOP_MARK = "_stopped"  # in a sweep's runs folder: written when the sweep is interrupted


def run_origin(path, spec: dict, run: Run) -> dict:
    """Where a sweep's run comes from, as its provenance records it (``origin`` of
    :func:`minirt.rl.ppo.train`): ``out``, the folder its recorded command names (``runs/<sweep>/<run>``, where
    ``python -m minirt sweep`` keeps it, on any machine), and ``sweep``: the sweep file (as given where it
    is relative, else relative to the working folder, else its name; None for a dict), the sweep's and the
    run's names and the run's grid point (env_id, variant, delta, seed)."""
    if isinstance(path, dict):
        file = None
    elif not Path(path).is_absolute():
        file = Path(path).as_posix()
    else:
        try:
            file = Path(path).resolve().relative_to(Path.cwd().resolve()).as_posix()
        except ValueError:
            file = Path(path).name
    return {"out": f"runs/{spec['name']}/{run.name}",
            "sweep": {"file": file, "name": spec["name"], "run": run.name, "env_id": run.env_id,
                      "variant": run.variant, "delta": run.delta, "seed": run.seed}}


def restate_provenance(path, results_dir="results") -> int:
    """Rewrite the provenance of a sweep's archived runs (``results/runs/<name>/``) as a run records it now:
    ``command`` the ``python -m minirt train`` line of its stored config (:func:`minirt.rl.common.train_command`),
    ``out`` and ``sweep`` as :func:`run_origin` gives them, each ``resumed`` entry's command that line with
    ``--resume``; the rest as it was. For runs that recorded the job runner's command line instead. A run's
    stored config must be its grid point's, setting for setting (the settings added to minirt since it ran at
    their defaults), else a ``ValueError``. Returns how many files changed (0 the second time)."""
    from .rl.common import train_command

    spec = load_sweep(path)
    config_cls = algorithm(spec.get("algo", "ppo")).Config
    fields = {f.name: f for f in dataclasses.fields(config_cls)}
    archive = Path(results_dir) / "runs" / spec["name"]
    changed = 0
    for run in expand(spec):
        run_dir = archive / run.name
        if not (run_dir / PROVENANCE).exists():
            continue
        prov = read_provenance(run_dir)
        stored = prov.get("config") or {}
        unknown = sorted(set(stored) - set(fields))
        if unknown:
            raise ValueError(f"{run_dir}: its config has settings minirt no longer has: {unknown}")
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in stored.items()}
        config = config_cls(**values)
        if config != run.config:
            differ = sorted(k for k in fields if getattr(config, k) != getattr(run.config, k))
            raise ValueError(f"{run_dir}: its stored config differs from its grid point's in {differ}")
        origin = run_origin(path, spec, run)
        command = train_command(config, origin["out"])
        new = {}
        for key, value in prov.items():
            if key == "command":
                value = command
            elif key == "resumed":
                value = [{**entry, "command": f"{command} --resume"} for entry in value]
            elif key == "sweep":
                continue
            new[key] = value
            if key == "out":
                new["out"], new["sweep"] = origin["out"], origin["sweep"]
        if new != prov or list(new) != list(prov):
            write_json(run_dir / PROVENANCE, new)
            changed += 1
    return changed


def _run_one(algo: str, config, out: str, origin: dict | None = None) -> str:
    """The job submitit runs: train, resuming from a checkpoint if one exists. It takes the run
    folder first, and does not start if its sweep was interrupted meanwhile. ``origin``: what
    :func:`run_origin` says of the run, for its provenance."""
    from .runs import hold_folder

    train = algorithm(algo).train
    out_path = run_folder(out)
    if is_finished(out_path):
        return out
    out_path.mkdir(parents=True, exist_ok=True)
    hold_folder(out_path)
    if (out_path.parent / STOP_MARK).exists():
        raise RuntimeError(f"{out}: the sweep was interrupted before this run started")
    resume = has_checkpoint(out_path)
    train(config, out=out_path, resume=resume, progress=False, overwrite=True, origin=origin)  # the sweep's own run folder
    return out


def run_sweep(path, executor: str = "local", partition: str | None = None, max_parallel: int | None = None,
              runs_dir="runs", results_dir="results", timeout_min: int = 24 * 60, only=(),
              progress: bool = False) -> Path:
    """Run (or finish) every run of the sweep file (those matching ``only``, see
    :func:`parse_only`), archive each as it ends, then aggregate. Returns the results CSV path.

    Runs already finished, in ``runs_dir`` or in the archive ``results/runs/<name>/``, are
    skipped without a job, so a grid can be finished over several sessions even when their
    ``runs_dir`` does not carry over. A run begun again in ``runs_dir`` (not finished there)
    is resumed even if the archive holds an older copy (the rule of :func:`run_state`, which
    ``--status`` prints). ``progress=True`` shows a tqdm bar of the runs finished (the
    command line's default)."""
    import submitit

    if max_parallel is not None and (isinstance(max_parallel, bool) or not isinstance(max_parallel, int)
                                     or max_parallel < 1):
        raise ValueError(f"max_parallel must be an integer >= 1 (or None: all cores); got {max_parallel!r}")
    if executor not in ("local", "slurm"):
        raise ValueError(f"executor must be 'local' or 'slurm'; got {executor!r}")
    if executor == "slurm" and not partition:
        raise ValueError("--executor slurm needs --partition")
    spec = load_sweep(path)
    runs = select(expand(spec), parse_only(only))
    for name, folder in (("runs_dir", runs_dir), ("results_dir", results_dir)):  # before any compute is spent
        check_writable(folder, name)
    archive = Path(results_dir) / "runs" / spec["name"]
    algo = spec.get("algo", "ppo")
    root = Path(runs_dir) / spec["name"]
    root.mkdir(parents=True, exist_ok=True)
    run_folder(root / "_submitit")  # submitit's logs, in the sweep's own folder (not through a link)
    if executor == "local":
        ex = submitit.LocalExecutor(folder=root / "_submitit")
        ex.update_parameters(timeout_min=timeout_min)
    elif executor == "slurm":
        if not partition:
            raise ValueError("--executor slurm needs --partition")
        ex = submitit.AutoExecutor(folder=root / "_submitit", cluster="slurm")
        ex.update_parameters(timeout_min=timeout_min, slurm_partition=partition, cpus_per_task=2)
    else:
        raise ValueError(f"executor must be 'local' or 'slurm'; got {executor!r}")
    limit = max_parallel or os.cpu_count() or 1
    # finished here (archived as they end, and again by aggregate) or only in the archive: no job for them
    done = {r.name for r in runs if run_state(root / r.name, archive / r.name) in ("archived", "finished")}
    for name in sorted(done):
        print(f"finished {name} (skipped)", flush=True)
    pending = sorted((r for r in runs if r.name not in done), key=lambda r: r.seed)  # seed 0 of every variant first
    running = []
    from tqdm.auto import tqdm

    bar = tqdm(total=len(runs), initial=len(done), unit="run", desc=spec["name"], dynamic_ncols=True,
               disable=not progress)

    def say(line):  # through the bar, so that neither garbles the other; flushed, for logs
        bar.write(line)
        sys.stdout.flush()

    os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core per run
    (root / STOP_MARK).unlink(missing_ok=True)
    with contextlib.closing(bar), _stop_jobs_on_interrupt(running, executor, root, say):
        while pending or running:
            while pending and (executor == "slurm" or len(running) < limit):
                run = pending.pop(0)
                job = ex.submit(_run_one, algo, run.config, str(root / run.name), run_origin(path, spec, run))
                running.append((run, job))
                say(f"submitted {run.name} ({job.job_id})")
            still = []
            for run, job in running:
                if job.done():
                    _result(run, job)
                    archive_run(root / run.name, archive / run.name)
                    say(f"finished {run.name}")
                    bar.update(1)
                else:
                    still.append((run, job))
            running[:] = still  # in place: the interrupt handler stops what is running
            bar.set_postfix(running=len(running), refresh=False)
            if running:
                time.sleep(2)
    return aggregate(path, runs_dir=runs_dir, results_dir=results_dir)


def _result(run: Run, job) -> None:
    """The end of a run's job: nothing if it trained, else a ``ValueError`` in one line, the last line of
    what the run raised (submitit hands back the job's whole traceback as text) and where its log is."""
    try:
        job.result()
    except Exception as err:  # noqa: BLE001 (any failure of the job, raised again as one line)
        raised = [m.group(1) for m in re.finditer(r"(?m)^\s*[A-Za-z_][\w.]*(?:Error|Exception): (.*)$", str(err))]
        said = raised[-1].strip() if raised else type(err).__name__  # what the run raised, its traceback's last line
        log = getattr(getattr(job, "paths", None), "stderr", None)
        raise ValueError(f"run {run.name} failed: {said[:300]}" + (f" (its log: {log})" if log else "")) from None


@contextlib.contextmanager
def _stop_jobs_on_interrupt(running: list, executor: str, root: Path, say):
    """On Ctrl-C or SIGTERM, stop the local jobs in ``running`` (``(run, job)`` pairs) before the
    sweep ends: submitit's local jobs ignore SIGTERM (and SIGINT too where the sweep was started
    in the background) and would go on writing their runs, beside the same runs resumed by the
    next sweep. A job not yet training sees the stop mark and does not start; one that trains is
    killed through the process id in its run folder's lock (a run killed at any moment resumes
    exactly, from its last checkpoint). SLURM jobs are left to the cluster (``scancel``)."""
    import signal
    import threading

    from .runs import folder_holder

    def stop(signum, frame):
        raise KeyboardInterrupt

    main = threading.current_thread() is threading.main_thread()  # signal handlers: main thread only
    previous = signal.signal(signal.SIGTERM, stop) if main else None
    try:
        yield
    except KeyboardInterrupt:
        if executor == "local":
            with atomic_write(root / STOP_MARK) as f:  # before the kills: no job starts after them
                f.write("stopped\n")
            for _, job in running:
                job.cancel()  # SIGINT to submitit's job, which passes it on
            def holders(wait_s: float) -> list[int]:
                """The pids still training a run, after waiting up to ``wait_s`` for none to."""
                deadline = time.monotonic() + wait_s
                while (held := [pid for run, _ in running if (pid := folder_holder(root / run.name))]) \
                        and time.monotonic() < deadline:
                    time.sleep(0.2)
                return held

            for pid in holders(5):  # what the SIGINT did not stop
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            holders(5)  # until the killed have let go of their folders
            for _, job in running:
                process = getattr(job, "_process", None)  # submitit's controller of the job
                if process is not None and process.poll() is None:
                    process.kill()
        names = ", ".join(run.name for run, _ in running) or "none"
        left = "runs stopped" if executor == "local" else "SLURM jobs left running (scancel stops them)"
        say(f"interrupted; {left}: {names}; the sweep resumes them when run again")
        raise
    finally:
        if main and previous is not None:  # None: a handler not set from Python, left as it was
            signal.signal(signal.SIGTERM, previous)


def _short(commit: str) -> str:
    """A commit id shortened to 12 characters, keeping the ``-dirty`` mark of a modified checkout."""
    return commit[:12] + ("-dirty" if commit.endswith("-dirty") else "")


def _stored_seeds(target: Path) -> dict[tuple, set]:
    """The seeds of each (env, variant, delta) row of an existing summary file."""
    if not target.exists():
        return {}
    return {(r["env_id"], r["variant"], r["delta"]): set(r["seeds"].split())
            for r in read_csv(target, ("env_id", "variant", "delta", "seeds"))}


def aggregate(path, runs_dir="runs", results_dir="results") -> Path:
    """Write ``results/<name>.csv`` and ``results/<name>_curves.csv`` from the finished runs (atomically).

    Finished runs in ``runs_dir`` are first copied to the archive ``results/runs/<name>/``
    (:func:`archive_run`); the summaries are computed from the archive. The first file has
    one row per env, variant and delta: the mean and standard error over seeds of the
    final-10% training return (and, in ``final_returns``, each seed's, in the order of
    ``seeds``) and of the last evaluation (greedy / mean actions; ``sampled_eval_*``: the sampled
    policy's, nan where the runs have none). The second
    has the learning curves: per run, the mean return of the episodes ending in each
    twentieth of the run's env steps, then the mean and standard error over seeds.

    Raises ``ValueError`` rather than write a summary that lacks seeds the stored one has
    (their runs are in neither place): delete the stored file to accept that.
    """
    spec = load_sweep(path)
    root = Path(runs_dir) / spec["name"]
    out_dir = Path(results_dir)
    archive = out_dir / "runs" / spec["name"]
    runs = expand(spec)
    groups: dict[tuple, list] = {}
    for run in runs:
        archive_run(root / run.name, archive / run.name)
        run_dir = run_folder(archive / run.name)
        if not is_finished(run_dir):
            continue
        prov = read_provenance(run_dir)
        groups.setdefault((run.env_id, run.variant, run.delta), []).append((run, run_dir, prov))
    target = out_dir / f"{spec['name']}.csv"
    for key, seeds in _stored_seeds(target).items():
        have = {str(r.seed) for r, _, _ in groups.get(key, [])}
        in_grid = any((r.env_id, r.variant, r.delta) == key for r in runs)
        if in_grid and not seeds <= have:
            raise ValueError(f"{target} has seeds {sorted(seeds)} of {key}, but only {sorted(have)} are finished in "
                             f"{root} or {archive}; run the missing ones, or delete {target} to accept fewer")
    out_dir.mkdir(parents=True, exist_ok=True)
    command = (f"minirt.sweep on a dict (name {spec['name']})" if isinstance(path, dict)
               else " ".join(["python -m minirt sweep", str(path)]))
    rows, curves = [], []
    for (env_id, variant, delta), items in groups.items():
        # each run's episodes and evaluations, read once: the summary and the curves use both
        episodes = [read_episodes(d) for _, d, _ in items]
        run_evals = [read_eval(d) if (d / EVALS).exists() else [] for _, d, _ in items]
        finals = [final_return(d, episodes=e) for (_, d, _), e in zip(items, episodes)]
        final_mean, final_se, n = mean_se(finals)
        evals = [final_eval(d, evals=e) for (_, d, _), e in zip(items, run_evals)]
        eval_mean, eval_se, _ = mean_se([e for e, _, _ in evals])
        sampled_mean, sampled_se, _ = mean_se([final_eval(d, "sampled", evals=e)[0]
                                               for (_, d, _), e in zip(items, run_evals)])
        env_steps = max(int(p.get("env_steps") or 0) for _, _, p in items)
        rows.append(dict(env_id=env_id, variant=variant, delta=delta, n_seeds=len(items),
                         seeds=" ".join(str(r.seed) for r, _, _ in items), steps=items[0][2].get("steps"),
                         env_steps=env_steps, final_return_mean=final_mean, final_return_se=final_se,
                         final_returns=" ".join(f"{v:.6g}" for v in finals),
                         eval_return_mean=eval_mean, eval_return_se=eval_se,
                         eval_episodes=" ".join(str(k) for _, k, _ in evals),
                         eval_length_mean=mean_se([length for _, _, length in evals])[0],
                         sampled_eval_return_mean=sampled_mean, sampled_eval_return_se=sampled_se,
                         wall_time_s=round(sum(p.get("wall_time_s", 0.0) for _, _, p in items), 1),
                         minirt_commit=" ".join(sorted({_short(c) for _, _, p in items for c in run_commits(p)})),
                         command=command))
        per_run = np.array([binned_returns(d, env_steps, episodes=e)
                            for (_, d, _), e in zip(items, episodes)])  # (seeds, bins)
        for b in range(CURVE_BINS):
            mean, se, k = mean_se(per_run[:, b])
            curves.append(dict(env_id=env_id, variant=variant, delta=delta,
                               env_steps=int(round((b + 1) * env_steps / CURVE_BINS)), n_seeds=k,
                               return_mean=mean, return_se=se, seeds=rows[-1]["seeds"], steps=rows[-1]["steps"],
                               minirt_commit=rows[-1]["minirt_commit"], command=command))
    write_csv(out_dir / f"{spec['name']}_curves.csv", CURVE_FIELDS, curves)
    write_csv(target, SUMMARY_FIELDS, rows)
    return target


def add_arguments(parser):
    """The ``python -m minirt sweep`` flags on ``parser``, their defaults those of :func:`run_sweep`;
    returns the command's handler, ``main_sweep``."""
    import inspect

    default = {k: p.default for k, p in inspect.signature(run_sweep).parameters.items()}
    parser.add_argument("file", help="the sweep's YAML file, e.g. configs/minigrid_small.yaml")
    parser.add_argument("--executor", choices=["local", "slurm"], default=default["executor"],
                        help="submitit executor: this machine, or a SLURM cluster")
    parser.add_argument("--partition", default=default["partition"], help="SLURM partition (with --executor slurm)")
    parser.add_argument("--max-parallel", type=int, default=default["max_parallel"],
                        help="local runs at once (default: all cores)")
    parser.add_argument("--runs-dir", default=default["runs_dir"],
                        help=f"where the runs write (default: {default['runs_dir']})")
    parser.add_argument("--results-dir", default=default["results_dir"],
                        help=f"where the summary CSV goes (default: {default['results_dir']})")
    parser.add_argument("--only", action="append", default=[], metavar="KEY=VALUE",
                        help="run only the grid points with this env_id, variant, delta or seed (repeatable; "
                             "aggregation still covers every finished run)")
    parser.add_argument("--aggregate-only", action="store_true", help="only aggregate the finished runs")
    parser.add_argument("--status", action="store_true",
                        help="list where each run stands (archived, finished, partial, not started); run nothing")
    return main_sweep


def main_sweep(args) -> int:
    if args.status:
        rows = status(args.file, runs_dir=args.runs_dir, results_dir=args.results_dir, only=args.only)
        width = max(len(r["name"]) for r in rows)
        for r in rows:
            steps = "" if r["state"] == "not started" else f"{r['logged_steps']:>10,} / {r['total_steps']:,} steps"
            resume = " (checkpoint: resumes)" if r["state"] == "partial" and r["checkpoint"] else ""
            print(f"{r['name']:{width}}  {r['state']:11}  {steps}{resume}")
        counts = {state: sum(r["state"] == state for r in rows) for state in STATES}
        print(", ".join(f"{n} {state}" for state, n in counts.items()) + f" (of {len(rows)})")
        return 0
    if args.aggregate_only:
        target = aggregate(args.file, runs_dir=args.runs_dir, results_dir=args.results_dir)
    else:
        target = run_sweep(args.file, executor=args.executor, partition=args.partition,
                           max_parallel=args.max_parallel, runs_dir=args.runs_dir, results_dir=args.results_dir,
                           only=args.only, progress=True)
    print(f"wrote {target}", file=sys.stderr)
    return 0
