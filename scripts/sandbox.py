"""Run a submission's code where it cannot reach the grader, the other submissions or the machine.

One :func:`run` is one fresh Python process for one job (the cells of one question, then the
expressions that probe its answers), and the only thing that comes back is data: a JSON object read
from a pipe, at most ``MAX_RESULT_BYTES``. Isolated (the grader is root, on Linux), the job's process

- starts as root only to set itself up: it unshares a mount, a network and an IPC namespace; lays
  an empty tmpfs over each hidden folder (the submissions, the autograder, the masters, the scores,
  the grader's home: whatever the caller names) and a fresh one over ``/tmp``, ``/var/tmp`` and
  ``/dev/shm``, re-exposing only what it needs (the interpreter's installation, the virtual
  environment, the folder minirt is imported from, its own folder); sets ``no_new_privs``; and drops
  to a uid and gid of its own (``SLOT_UID + k``, no supplementary groups, no entry in
  ``/etc/passwd``), which no other job holds meanwhile (:class:`_Slot`);
- then lowers its resource limits, hard and soft, before any job code runs: CPU seconds, address
  space, file size, open files, processes and threads (per uid), no core dumps;
- works in its own empty folder (mode 700; also ``HOME`` and ``TMPDIR``), in a new session, with a
  scrubbed environment (``python -I``: no ``PYTHONPATH``, no user site; one BLAS and OpenMP thread;
  matplotlib's Agg backend), no standard input and no network (its loopback is down);
- is killed at the end or at the timeout, with its process group and, under its uid, every process of
  that uid (a child that left the group by ``setsid`` or a double fork dies too); its folder and what
  its uid left in the world-writable folders are removed.

``pure=True`` (questions that say *predict*, *derive* or *by hand*) adds ``python -S`` (no
site-packages on the path) and an audit hook (``sys.addaudithook``; code in the process cannot remove
it) that refuses to open any file outside the standard library and the job's folder, to import the
modules that start processes or load shared libraries, and to start a process: minirt, numpy and
torch cannot be imported there.

What the job can still do: read the files every user may read outside the hidden folders, and use
the CPU and memory its limits allow. Its results are only as trustworthy as the process that computed
them: the caller compares them with values it holds and never takes a verdict from the job.
``same_user=True`` runs the job without any of the isolation, under the caller's uid: for code the
caller trusts (a reference solution), or when told to.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

SLOT_UID = 61000  # the uid of slot 0; slot k runs as SLOT_UID + k
SLOTS = 256
SLOT_LOCKS = Path("/run/minirt-sandbox")  # root's: a job's uid cannot make or hold these locks
MAX_RESULT_BYTES = 8 * 2**20
WORLD_WRITABLE = ("/tmp", "/var/tmp", "/dev/shm")


@dataclass(frozen=True)
class Limits:
    """What one job may use: ``cpu_seconds`` of CPU time, ``memory_bytes`` of address space, files of at
    most ``file_bytes``, ``open_files`` descriptors and ``processes`` processes and threads of its uid."""
    cpu_seconds: int = 900
    memory_bytes: int = 6 * 2**30
    file_bytes: int = 64 * 2**20
    open_files: int = 256
    processes: int = 64


# The job's process runs this first (passed with -c: it needs no file the job's uid can read). As root it
# unshares a private mount namespace, lays an empty tmpfs over each hidden folder (re-exposing inside it
# only what the job needs: the interpreter, the virtual environment, minirt, its own folder), sets
# no_new_privs, drops to the job's uid; then the limits, and only then the job's own code.
CHILD = r"""
import json, os, sys
job = json.loads(sys.stdin.read())
result_fd = job["result_fd"]
if job["uid"] is not None:
    try:
        import ctypes, tempfile
        libc = ctypes.CDLL(None, use_errno=True)
        def _ok(code, what):
            if code != 0:
                errno = ctypes.get_errno()
                raise OSError(errno, f"{what}: {os.strerror(errno)}")
        MS_BIND, MS_MOVE, MS_REC, MS_PRIVATE, MS_NOSUID, MS_NODEV = 4096, 8192, 16384, 1 << 18, 2, 4
        # mounts, network (a loopback that is down: no way out) and System V IPC of its own
        _ok(libc.unshare(0x20000 | 0x40000000 | 0x08000000), "unshare(CLONE_NEWNS | CLONE_NEWNET | CLONE_NEWIPC)")
        _ok(libc.mount(None, b"/", None, MS_REC | MS_PRIVATE, None), "mount --make-rprivate /")
        os.umask(0o022)  # the folders made inside a tmpfs must be traversable by the job's uid
        staging = tempfile.mkdtemp(prefix="minirt-stage-", dir="/")
        for hidden in job["hidden"]:
            inside = [x for x in job["exposed"] if (x + "/").startswith(hidden + "/") and x != hidden]
            staged = []
            for i, path in enumerate(inside):
                spot = os.path.join(staging, str(len(os.listdir(staging))))
                os.mkdir(spot)
                _ok(libc.mount(path.encode(), spot.encode(), None, MS_BIND | MS_REC, None), f"bind {path}")
                staged.append((spot, path))
            options = b"mode=1777,size=256m" if hidden in job["scratch"] else b"mode=755,size=1m"
            _ok(libc.mount(b"none", hidden.encode(), b"tmpfs", MS_NOSUID | MS_NODEV, options), f"tmpfs over {hidden}")
            for spot, path in staged:
                os.makedirs(path, exist_ok=True)
                _ok(libc.mount(spot.encode(), path.encode(), None, MS_MOVE, None), f"move {path}")
        for spot in os.listdir(staging):
            os.rmdir(os.path.join(staging, spot))
        os.rmdir(staging)
        _ok(libc.prctl(38, 1, 0, 0, 0), "prctl(PR_SET_NO_NEW_PRIVS)")
        os.setgroups([])
        os.setgid(job["uid"])
        os.setuid(job["uid"])
        os.umask(0o077)
        del libc
        for name in [m for m in sys.modules if m == "ctypes" or m.startswith(("ctypes.", "_ctypes"))]:
            del sys.modules[name]
    except BaseException as e:
        os.write(result_fd, json.dumps({"grader_error": f"{type(e).__name__}: {e}"}).encode())
        os._exit(3)
import resource
for name, value in job["limits"].items():
    resource.setrlimit(getattr(resource, name), (value, value))
os.chdir(job["folder"])
os.close(0)
if job["pure"]:
    _allowed = tuple(os.path.realpath(p) + os.sep for p in job["readable"])
    _refused = {"ctypes.dlopen", "ctypes.call_function", "ctypes.dlsym", "subprocess.Popen", "os.system",
                "os.exec", "os.posix_spawn", "os.spawn", "os.fork", "os.forkpty", "pty.spawn"}
    # modules that start processes without an audit event of their own (_posixsubprocess.fork_exec)
    _unimportable = {"_posixsubprocess", "subprocess", "_ctypes", "ctypes", "multiprocessing", "_multiprocessing"}
    for _name in [m for m in sys.modules if m.split(".")[0] in _unimportable]:
        del sys.modules[_name]

    def _hook(event, args, _allowed=_allowed, _refused=_refused, _unimportable=_unimportable,
              _realpath=os.path.realpath, _str=str, _isinstance=isinstance, _int=int):
        if event in _refused:
            raise PermissionError(f"{event} is not allowed here")
        if event == "import" and args and _str(args[0]).split(".")[0] in _unimportable:
            raise ImportError(f"{args[0]} cannot be imported here")
        if event == "open" and args and not _isinstance(args[0], _int):
            path = _realpath(_str(args[0]))
            if not (path + "/").startswith(_allowed) and path not in ("/dev/null", "/dev/urandom"):
                raise PermissionError(f"this grader runs without the file {path}")
    sys.addaudithook(_hook)
exec(compile(job["runner"], "<grader>", "exec"), {"__name__": "__grader__", "JOB": job, "RESULT_FD": result_fd})
"""


def isolation_problem() -> str | None:
    """Why submissions cannot run isolated here (``None`` if they can): it takes root, to give each job
    a uid and a mount namespace of its own (Linux)."""
    if not sys.platform.startswith("linux"):
        return "isolating a submission needs Linux (a uid and a mount namespace of its own)"
    if os.geteuid() != 0:
        return ("the grader is not root, so it cannot run each submission under a uid of its own: "
                "run it with sudo, or pass --same-user to grade under your own uid (a submission can then "
                "read and change every file you can)")
    return None


class _Slot:
    """A uid no other job uses while this one runs, in this process or any other: slot k is held by an
    exclusive lock on ``SLOT_LOCKS/k.lock`` (released when its holder ends, however it ends)."""

    def __enter__(self):
        import fcntl

        SLOT_LOCKS.mkdir(mode=0o700, exist_ok=True)
        for k in range(SLOTS):
            fd = os.open(SLOT_LOCKS / f"{k}.lock", os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            self.fd, self.uid = fd, SLOT_UID + k
            return self
        raise RuntimeError(f"all {SLOTS} sandbox slots are in use")

    def __exit__(self, *exc):
        os.close(self.fd)


def _kill_uid(uid: int) -> None:
    """Every process of ``uid`` (none may be left once its job is over): ``kill -KILL -1`` as that uid."""
    subprocess.run(["kill", "-KILL", "-1"], user=uid, group=uid, extra_groups=[], stdin=subprocess.DEVNULL,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd="/", env={"PATH": "/usr/bin:/bin"},
                   timeout=30, check=False)


def _remove_left_files(uid: int, keep=()) -> list[str]:
    """What ``uid`` left in the world-writable folders (top-level entries it owns, but ``keep``), removed."""
    removed = []
    for folder in WORLD_WRITABLE:
        try:
            entries = list(os.scandir(folder))
        except OSError:
            continue
        for entry in entries:
            try:
                info = entry.stat(follow_symlinks=False)
            except OSError:
                continue
            if info.st_uid != uid or entry.path in keep:
                continue
            removed.append(entry.path)
            if stat.S_ISDIR(info.st_mode):
                shutil.rmtree(entry.path, ignore_errors=True)
            else:
                try:
                    os.unlink(entry.path)
                except OSError:
                    pass
    return removed


def _read_capped(fd: int, out: list) -> None:
    chunks, size = [], 0
    with os.fdopen(fd, "rb") as f:
        while size <= MAX_RESULT_BYTES:
            chunk = f.read(65536)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    out.append(b"".join(chunks))


def interpreter() -> str:
    """The Python the jobs run: this one, called by its path inside the real folder of its virtual
    environment (the job's uid may not follow a link in the caller's folders to it)."""
    if sys.prefix != sys.base_prefix:
        return os.path.join(os.path.realpath(sys.prefix), "bin", os.path.basename(sys.executable))
    return os.path.realpath(sys.executable)


_EXPOSED: list[str] = []


def exposed_paths() -> list[str]:
    """What a job needs to see even inside a hidden folder: the interpreter's installation, the virtual
    environment and the folder minirt is imported from *by the jobs' interpreter* (an editable install
    points into its checkout, wherever that is: in /tmp, say, which every job gets empty)."""
    if not _EXPOSED:
        paths = {os.path.realpath(sys.base_prefix), os.path.realpath(sys.prefix)}
        asked = subprocess.run([interpreter(), "-I", "-c", "import importlib.util as u\n"
                                "s = u.find_spec('minirt')\nprint(s.origin if s and s.origin else '')"],
                               capture_output=True, text=True, timeout=120, cwd="/", env={"PATH": "/usr/bin:/bin"})
        origin = asked.stdout.strip()
        if asked.returncode == 0 and origin:
            paths.add(os.path.realpath(os.path.dirname(origin)))
        _EXPOSED[:] = sorted(paths)
    return list(_EXPOSED)


def outermost(paths) -> list[str]:
    """``paths`` resolved, without those that lie inside another of them."""
    resolved = sorted({os.path.realpath(p) for p in paths}, key=len)
    kept = []
    for path in resolved:
        if not any((path + "/").startswith(k.rstrip("/") + "/") for k in kept):
            kept.append(path)
    return kept


def run(runner: str, payload: dict, *, pure: bool, timeout: float, same_user: bool = False,
        hidden=(), files: dict | None = None, limits: Limits = Limits(), keep_stderr: bool = False) -> dict:
    """Run ``runner`` (Python source; it sees ``JOB``, the job's dict with ``payload`` under
    ``"payload"``, and ``RESULT_FD``, where it writes its JSON result) in a fresh sandboxed process.

    ``hidden``: folders the job must not see (each is covered by an empty tmpfs in its mount namespace;
    the grader's home is always among them). Its uid is one of ``SLOT_UID + k`` that no other job holds
    meanwhile (:class:`_Slot`). ``same_user``: no namespace, no other uid (for code the caller trusts,
    or when told to). ``files``: ``{relative path: bytes}`` written into the job's folder first (a cache
    it may read, say).

    Returns ``{"result": <the decoded JSON, or None>, "error": <"" or why there is no result, to follow
    "its process": "took over 60 s", ...>,
    "seconds": <wall time>, "left_files": [...], "stderr": <its last 4,000 characters if keep_stderr>}``.
    """
    if not same_user and (problem := isolation_problem()):
        raise PermissionError(problem)
    if same_user:
        return _run(runner, payload, pure=pure, timeout=timeout, uid=None, hidden=(), files=files, limits=limits,
                    keep_stderr=keep_stderr)
    with _Slot() as slot:
        return _run(runner, payload, pure=pure, timeout=timeout, uid=slot.uid, hidden=hidden, files=files,
                    limits=limits, keep_stderr=keep_stderr)


def _run(runner, payload, *, pure, timeout, uid, hidden, files, limits, keep_stderr) -> dict:
    same_user = uid is None
    folder = os.path.realpath(tempfile.mkdtemp(prefix="minirt-job-"))
    os.chmod(folder, 0o700)
    for name, data in (files or {}).items():
        target = Path(folder, name)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    if uid is not None:
        for path in [folder, *(str(p) for p in Path(folder).rglob("*"))]:
            os.chown(path, uid, uid, follow_symlinks=False)
    stdlib = {sysconfig.get_paths()[k] for k in ("stdlib", "platstdlib")}
    scratch = [] if same_user else [os.path.realpath(p) for p in WORLD_WRITABLE if os.path.isdir(p)]
    hide = [] if same_user else outermost([*hidden, str(Path.home()), *scratch])
    hide = [h for h in hide if os.path.isdir(h) and h != "/"]
    job = {"payload": payload, "pure": pure, "runner": runner, "uid": uid, "folder": folder,
           "hidden": hide, "scratch": scratch, "exposed": sorted({*exposed_paths(), folder}),
           "readable": sorted({*stdlib, folder}),
           "limits": {"RLIMIT_CPU": int(limits.cpu_seconds), "RLIMIT_AS": int(limits.memory_bytes),
                      "RLIMIT_FSIZE": int(limits.file_bytes), "RLIMIT_NOFILE": int(limits.open_files),
                      "RLIMIT_NPROC": int(limits.processes), "RLIMIT_CORE": 0}}
    if same_user:
        job["limits"].pop("RLIMIT_NPROC")  # counted per uid: the caller's own processes would count too
    env = {"PATH": "/usr/bin:/bin", "HOME": folder, "TMPDIR": folder, "LC_ALL": "C.UTF-8",
           "MPLBACKEND": "Agg", "MPLCONFIGDIR": os.path.join(folder, ".matplotlib"),
           "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    if "ATEN_CPU_CAPABILITY" in os.environ:  # which torch kernels: the caller's choice holds in the job too
        env["ATEN_CPU_CAPABILITY"] = os.environ["ATEN_CPU_CAPABILITY"]
    read_end, write_end = os.pipe()
    job["result_fd"] = write_end
    command = [interpreter(), "-I", *(["-S"] if pure else []), "-c", CHILD]
    start = time.perf_counter()
    error, stderr_file = "", (tempfile.TemporaryFile() if keep_stderr else None)
    try:
        proc = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                stderr=stderr_file or subprocess.DEVNULL, cwd=folder, env=env,
                                pass_fds=(write_end,), start_new_session=True, umask=0o077)
    except BaseException:
        os.close(read_end)
        os.close(write_end)
        shutil.rmtree(folder, ignore_errors=True)
        raise
    os.close(write_end)
    received: list = []
    reader = threading.Thread(target=_read_capped, args=(read_end, received), daemon=True)
    reader.start()
    left = []
    try:
        try:
            proc.stdin.write(json.dumps(job).encode())
            proc.stdin.close()
        except BrokenPipeError:
            pass
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            error = f"took over {timeout:.0f} s"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait()
        if uid is not None:
            _kill_uid(uid)
            left = _remove_left_files(uid, keep=(folder,))
        reader.join(timeout=10)
        shutil.rmtree(folder, ignore_errors=True)
    seconds = time.perf_counter() - start
    data = received[0] if received else b""
    result = None
    if not error:
        if len(data) > MAX_RESULT_BYTES:
            error = f"sent a result over {MAX_RESULT_BYTES // 2**20} MiB"
        elif not data:
            error = "ended before it reported (a crash, a resource limit, or an exit of its own)"
        else:
            try:
                result = json.loads(data)
            except (ValueError, RecursionError):
                error = "sent a result that is not JSON"
    tail = ""
    if stderr_file is not None:
        stderr_file.seek(0, os.SEEK_END)
        stderr_file.seek(max(0, stderr_file.tell() - 4000))
        tail = stderr_file.read().decode(errors="replace")
        stderr_file.close()
    return {"result": result, "error": error, "seconds": seconds, "left_files": left, "stderr": tail}
