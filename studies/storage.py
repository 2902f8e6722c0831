"""Where a study's trials live: optuna storages, the default journal file, and resumption.

Default: one optuna ``JournalStorage(JournalFileBackend(path))`` file per study,
``<results>/study.journal``, safe for several worker processes on one host and readable by
``optuna-dashboard <results>/study.journal``. Any optuna RDB URL works too
(``sqlite:///study.db`` for one writer, ``postgresql://user:pw@host/db`` for many hosts).

Each architecture of a study is one optuna study in the storage, named ``<study>:<arch>``
(``paper-wheel-loader:pst-oc-paper``), so that each has a fixed search space that any sampler handles.
The study file's design space is stored with it (``space_digest``); resuming with a changed
space is refused. So is resuming after the contents of an input changed (the digest of each,
:data:`INPUTS_ATTR`, :func:`pstopt.studies.study.input_digests`), naming it, unless the run
re-scores the finished trials (``--rescore``, :func:`pstopt.studies.search.rescore`).

Resumption: a run killed at any moment leaves (a) finished trials, which are kept, (b) trials
asked but not told, left RUNNING, which :func:`stale_trials` finds (their worker process is
gone) so that the next run evaluates and finishes them, and (c) possibly a journal line cut
short, a line damaged anywhere and a lock file, which :func:`open_storage` repairs (or refuses,
see :func:`repair_journal`) before anything else reads the file.

Several hosts share a PostgreSQL database (``pip install 'pstopt[postgres]'``):
:func:`open_rdb` serialises optuna's table set-up between them.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import time
from pathlib import Path

JOURNAL_NAME = "study.journal"
#: A journal lock held longer than this is a leftover of a killed process (writes take ms). [s]
LOCK_GRACE_S = 5
#: RUNNING trials without a worker mark older than this are stale. [s]
UNMARKED_STALE_S = 60.0
#: Worker mark of a trial a journal repair set back to running: stale at once.
REPAIRED_MARK = "repaired"


def is_journal(url: str) -> bool:
    """Whether a storage string names a journal file (``*.journal`` or ``journal:PATH``)."""
    return url.startswith("journal:") or url.endswith(".journal")


def journal_path(url: str) -> Path:
    return Path(url[len("journal:") :] if url.startswith("journal:") else url)


def repair_journal(path: Path, *, full: bool = True) -> list[str]:
    """Repair a journal a kill or a damaged disk left behind; returns one line per repair.

    - a lock file older than :data:`LOCK_GRACE_S` (its holder was killed) is removed;
    - a last line cut short (no newline: that write never completed) is dropped;
    - with ``full``, damaged lines elsewhere (not a JSON journal record) are dropped, every
      readable finished trial is kept, and a trial a damaged line may have belonged to that
      is no longer whole is set back to running so that the next run evaluates it again
      (:func:`stale_trials`; its parameters decide its results). The original is kept beside
      the journal as ``study.journal.damaged-<time>``.

    Raises :class:`InputError` (nothing changed) when a damaged line held a study or trial
    record that later lines refer to: optuna numbers studies and trials by their position in
    the journal, so dropping it would give later records to the wrong trials. The message says
    how to go on from the trials before it.
    """
    repairs: list[str] = []
    lock = Path(f"{path}.lock")
    try:
        if time.time() - os.lstat(lock).st_mtime > LOCK_GRACE_S:
            lock.unlink(missing_ok=True)
            repairs.append(f"{lock}: removed a lock left by a killed process")
    except FileNotFoundError:
        pass
    if not path.exists() or path.stat().st_size == 0:
        return repairs
    if _ends_cut_short(path):
        from optuna.storages.journal import JournalFileOpenLock

        lock = JournalFileOpenLock(str(path), grace_period=LOCK_GRACE_S)
        lock.acquire()  # optuna appends under this lock: no line is being written
        try:
            if _ends_cut_short(path):
                with open(path, "rb+") as fh:
                    data_end = fh.seek(0, os.SEEK_END)
                    block = min(data_end, 1 << 20)
                    fh.seek(data_end - block)
                    cut = fh.read(block).rfind(b"\n")
                    fh.truncate(0 if cut < 0 else data_end - block + cut + 1)
                repairs.append(f"{path}: dropped a last line cut short by a kill")
        finally:
            lock.release()
    if full:
        message = _repair_damaged_lines(path)
        if message:
            repairs.append(message)
    return repairs


def _ends_cut_short(path: Path) -> bool:
    """Whether a journal's last line has no line break (a write that never completed)."""
    with open(path, "rb") as fh:
        fh.seek(-1, os.SEEK_END)
        return fh.read(1) != b"\n"


# optuna's journal operation codes (optuna.storages.journal._storage.JournalOperation)
_CREATE_STUDY, _CREATE_TRIAL, _SET_STATE = 0, 4, 6
_STUDY_OPS, _TRIAL_OPS = (1, 2, 3), (5, 6, 7, 8, 9)
_OP_CODES = range(0, 11)
_FINISHED = (1, 2, 3)  # TrialState COMPLETE, PRUNED, FAIL
_OP_START = b'{"op_code"'
#: Fields optuna's replay reads from each kind of record without a default.
_REQUIRED = {
    0: ("study_name", "directions"),
    2: ("user_attr",),
    3: ("system_attr",),
    4: ("datetime_start",),
    5: ("param_name", "param_value_internal", "distribution"),
    6: ("state", "values"),
    7: ("step", "intermediate_value"),
    8: ("user_attr",),
    9: ("system_attr",),
}


def _record(raw: bytes):
    """A journal record from one line, or None when the line is damaged."""
    try:
        op = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        return None
    if (
        not isinstance(op, dict)
        or not isinstance(op.get("op_code"), int)
        or op["op_code"] not in _OP_CODES
        or "worker_id" not in op
    ):
        return None
    code = op["op_code"]
    if (code in (_CREATE_TRIAL, *_STUDY_OPS) and not isinstance(op.get("study_id"), int)) or (
        code in _TRIAL_OPS and not isinstance(op.get("trial_id"), int)
    ):
        return None
    if not all(key in op for key in _REQUIRED.get(code, ())):
        return None
    return op


def _parse_journal(data: bytes) -> list[tuple[int, bytes | None, dict | None]]:
    """``(line, raw, record)`` per line; a damaged line has record None. A line holding a
    record glued after a fragment (a write cut short, then another appended) gives the
    fragment as damaged and the record after it."""
    items = []
    for number, raw in enumerate(data.split(b"\n")[:-1], start=1):
        op = _record(raw)
        if op is not None:
            items.append((number, raw, op))
            continue
        items.append((number, None, None))
        at = raw.rfind(_OP_START)
        if at > 0:
            op = _record(raw[at:])
            if op is not None:
                items.append((number, raw[at:], op))
    return items


def _repair_damaged_lines(path: Path) -> str | None:
    from optuna.storages.journal import JournalFileOpenLock

    if all(_record(raw) is not None for raw in path.read_bytes().split(b"\n")[:-1]):
        return None
    lock = JournalFileOpenLock(str(path), grace_period=LOCK_GRACE_S)
    lock.acquire()  # no other process appends while the file is rewritten
    try:
        return _rewrite_damaged(path)
    finally:
        lock.release()


def _rewrite_damaged(path: Path) -> str | None:
    items = _parse_journal(path.read_bytes())
    damaged = [number for number, _, op in items if op is None]
    if not damaged:
        return None
    trial_study, keys, finishing, state, suspects = _replay(path, items, damaged[0])
    reopen = _lost_a_record(suspects, keys, trial_study, state)
    drop = {finishing[t] for t in reopen}
    out = [
        json.dumps(op, separators=(",", ":")).encode() if raw is None else raw
        for index, (_, raw, op) in enumerate(items)
        if op is not None and index not in drop
    ]
    for tid in reopen:  # marked as repaired: stale for the next run, whatever its worker
        out.append(
            json.dumps(
                {
                    "op_code": 8,
                    "worker_id": "pstopt-repair",
                    "trial_id": tid,
                    "user_attr": {"worker": REPAIRED_MARK},
                },
                separators=(",", ":"),
            ).encode()
        )
    backup = _replace_journal(path, out)
    lines = ", ".join(map(str, damaged[:5])) + (" ..." if len(damaged) > 5 else "")
    again = (
        f"; {len(reopen)} finished trial(s) they belonged to lost a record and will be "
        "evaluated again"
        if reopen
        else "; no finished trial lost"
    )
    return (
        f"{path}: dropped {len(damaged)} damaged line(s) (line {lines}){again}; "
        f"the original is kept as {backup.name}"
    )


def _replay(path: Path, items: list, first_bad: int):
    """Replay a journal's records (``items``: line, raw bytes, record or None where damaged)
    as optuna numbers them (studies and trials by their creation records): per trial its
    study, the keys its records set, the index of its finishing record and its state, and the
    trials running at a damaged line (the suspects). A record that refers to a study or trial
    not created before it (its creation lost) is an :class:`InputError` saying what to do."""
    names: dict[str, int] = {}
    n_trials = 0
    trial_study: dict[int, int] = {}
    running: set[int] = set()
    suspects: set[int] = set()
    keys: dict[int, set] = {}
    finishing: dict[int, int] = {}  # trial id -> index of its finishing record
    state: dict[int, int] = {}
    first_index = next(i for i, (_, _, op) in enumerate(items) if op is None)
    for index, (number, _, op) in enumerate(items):
        if op is None:
            suspects |= running
            continue
        code = op["op_code"]
        bad_ref = False
        if code == _CREATE_STUDY:
            names.setdefault(op.get("study_name"), len(names))
        elif code in _STUDY_OPS:
            bad_ref = op["study_id"] >= len(names)
        elif code == _CREATE_TRIAL:
            bad_ref = op["study_id"] >= len(names)
            if not bad_ref:
                tid, n_trials = n_trials, n_trials + 1
                trial_study[tid] = op["study_id"]
                state[tid] = op.get("state", 0)
                keys[tid] = (
                    {f"p:{k}" for k in op.get("params", {})}
                    | {f"u:{k}" for k in op.get("user_attrs", {})}
                    | {f"s:{k}" for k in op.get("system_attrs", {})}
                )
                if state[tid] == 0:
                    running.add(tid)
        elif code in _TRIAL_OPS:
            tid = op["trial_id"]
            bad_ref = tid >= n_trials
            if not bad_ref and tid in running:
                if code == 5:
                    keys[tid].add(f"p:{op.get('param_name')}")
                elif code == 8:
                    keys[tid] |= {f"u:{k}" for k in op.get("user_attr", {})}
                elif code == 9:
                    keys[tid] |= {f"s:{k}" for k in op.get("system_attr", {})}
                elif code == _SET_STATE and op.get("state") in _FINISHED:
                    running.discard(tid)
                    state[tid] = op["state"]
                    finishing[tid] = index
        if bad_ref:
            from pstopt.errors import InputError, Problem

            kept = sum(
                1
                for t, v in state.items()
                if v in (1, 2) and finishing.get(t, first_index) < first_index
            )
            raise InputError(
                Problem(
                    str(path),
                    first_bad,
                    None,
                    f"damaged line, not a journal record; line {number} refers to a study or trial "
                    "it must have created, so the journal cannot be repaired without giving later "
                    "records to the wrong trials. Nothing was changed. "
                    + (
                        f"To go on from the {kept} trials finished before it, keep lines "
                        f"1-{first_bad - 1} only (head -n {first_bad - 1} {path} > {path}.cut && mv "
                        f"{path}.cut {path}; keep a copy first), or start again with a new --out "
                        "folder"
                        if first_bad > 1
                        else "Start again with a new --out folder"
                    ),
                )
            )
    return trial_study, keys, finishing, state, suspects


def _lost_a_record(suspects: set, keys: dict, trial_study: dict, state: dict) -> list[int]:
    """The suspect trials that finished but lack a key every other finished trial of their
    study (same state) has: they lost a record, to be set back to running (their finishing
    record dropped)."""
    reopen = []
    for tid in sorted(suspects):
        if state.get(tid) not in (1, 2):
            continue
        peers = [
            keys[t]
            for t in keys
            if t not in suspects
            and trial_study[t] == trial_study[tid]
            and state.get(t) == state[tid]
        ]
        if peers and not set.intersection(*peers) <= keys[tid]:
            reopen.append(tid)
    return reopen


def _replace_journal(path: Path, records: list[bytes]) -> Path:
    """Write ``records`` (one a line) in place of the journal ``path``, atomically, its
    original copied beside it first (``.damaged-<time>``); returns the copy's path."""
    stamp = time.strftime("%Y%m%dT%H%M%S")
    backup, k = Path(f"{path}.damaged-{stamp}"), 1
    while backup.exists():
        backup, k = Path(f"{path}.damaged-{stamp}-{k}"), k + 1
    shutil.copy2(path, backup)
    tmp = Path(f"{path}.repairing")
    with open(tmp, "wb") as fh:
        fh.write(b"\n".join(records) + b"\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return backup


def open_storage(url: str, *, repairs: list | None = None, full_repair: bool = True):
    """An optuna storage for a journal file path or an RDB URL (created if missing).

    A journal is repaired first (:func:`repair_journal`; ``full_repair=False`` checks only its
    end and lock, for worker processes whose parent checked the whole file); what was repaired
    is appended to ``repairs``, one line each.
    """
    import optuna
    from optuna.storages.journal import JournalFileOpenLock

    if is_journal(url):
        path = journal_path(url)
        path.parent.mkdir(parents=True, exist_ok=True)
        done = repair_journal(path, full=full_repair)
        if repairs is not None:
            repairs.extend(done)
        lock = JournalFileOpenLock(str(path), grace_period=LOCK_GRACE_S)
        return optuna.storages.JournalStorage(_journal_backend()(str(path), lock_obj=lock))
    return open_rdb(url)


def _journal_backend():
    """optuna's ``JournalFileBackend`` with its fsync per record deferred to :func:`sync`.

    Each record is still written to the file (handed to the kernel) before optuna goes on, under
    the journal's lock, so a process killed at any instant (SIGKILL) loses no record it wrote:
    a killed process's writes are the kernel's. Only a crash of the machine itself could lose
    what was written since the last :func:`sync`, which the workers call once per batch
    (optuna calls fsync once per record: 10 per trial, most of a one-level search's time)."""
    from optuna.storages.journal import JournalFileBackend
    from optuna.storages.journal._file import get_lock_file

    class DeferredSyncBackend(JournalFileBackend):
        unsynced = False

        def append_logs(self, logs):
            text = "\n".join(json.dumps(log, separators=(",", ":")) for log in logs) + "\n"
            with get_lock_file(self._lock):
                with open(self._file_path, "ab") as f:
                    f.write(text.encode("utf-8"))
            self.unsynced = True

        def sync(self):
            if self.unsynced:
                fd = os.open(self._file_path, os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
                self.unsynced = False

    return DeferredSyncBackend


def sync(storage) -> None:
    """Make a journal's records written so far durable (one fsync); nothing for an RDB."""
    backend = getattr(storage, "_backend", None)
    if hasattr(backend, "sync"):
        backend.sync()


#: Key of the PostgreSQL advisory lock that serialises the set-up of the tables (any value
#: that no other application on the same server uses; "pstopt" in ASCII).
SETUP_LOCK_KEY = 0x7073746F7074


def open_rdb(url: str):
    """An optuna ``RDBStorage``, safe when several hosts open a new database at once.

    optuna creates its tables (and stamps their schema version) on first use without a lock:
    two processes doing that at the same moment on PostgreSQL collide in the catalogue
    (``IntegrityError`` on ``pg_type_typname_nsp_index``, sqlalche.me/e/21/gkpj). On PostgreSQL
    the set-up therefore runs under a server-wide advisory lock; on other databases a
    collision is retried (the table exists by then). A missing driver is an input error.
    """
    import optuna
    import sqlalchemy
    from sqlalchemy import exc as sa_exc

    from pstopt.errors import InputError, Problem

    def build():
        try:
            return optuna.storages.RDBStorage(url)
        except ImportError as e:
            cause = getattr(e.__cause__, "name", None) or str(e.__cause__ or e)
            if url.startswith(("postgresql://", "postgresql+psycopg://")):
                extra = (
                    "pip install 'pstopt[postgres]' (psycopg 3, which a plain "
                    "postgresql:// URL needs with SQLAlchemy 2.1)"
                )
            elif url.startswith("postgresql"):
                extra = (
                    "install that driver, or use postgresql:// with "
                    "pip install 'pstopt[postgres]' (psycopg 3)"
                )
            else:
                extra = "install the database driver SQLAlchemy names for this URL"
            raise InputError(
                Problem(
                    "--storage",
                    None,
                    None,
                    f"no database driver for {redact(url)!r} (missing {cause}): " + extra,
                )
            ) from None

    def unreachable(e):
        first = str(getattr(e, "orig", None) or e).strip().splitlines()[0]
        return InputError(Problem("--storage", None, None, f"cannot open {redact(url)!r}: {first}"))

    if url.startswith("postgresql"):
        try:
            engine = sqlalchemy.create_engine(url, poolclass=sqlalchemy.pool.NullPool)
            conn = engine.connect()
        except ImportError:
            return build()  # says which driver is missing
        except sa_exc.OperationalError as e:
            raise unreachable(e) from None
        try:
            conn.execute(sqlalchemy.text("SELECT pg_advisory_lock(:k)"), {"k": SETUP_LOCK_KEY})
            return build()
        finally:
            try:
                conn.execute(
                    sqlalchemy.text("SELECT pg_advisory_unlock(:k)"), {"k": SETUP_LOCK_KEY}
                )
            finally:
                conn.close()
                engine.dispose()
    for attempt in range(5):
        try:
            return build()
        except (sa_exc.IntegrityError, sa_exc.ProgrammingError, sa_exc.OperationalError) as e:
            if attempt == 4:
                if isinstance(e, sa_exc.OperationalError):
                    raise unreachable(e) from None
                raise
            time.sleep(0.2 * (attempt + 1))
    raise AssertionError("not reached")


def absolute(url: str) -> str:
    """A storage URL that names the same store from any working folder: a journal's path or a
    SQLite file made absolute; a server URL as it is."""
    if is_journal(url):
        return str(journal_path(url).resolve())
    if is_sqlite(url) and not url[len("sqlite:///") :].startswith("/"):
        return "sqlite:///" + str(Path(url[len("sqlite:///") :]).resolve())
    return url


def redact(url: str) -> str:
    """A storage URL without its password."""
    import re

    return re.sub(r"(://[^:/@]+:)[^@]+@", r"\1***@", url)


def is_sqlite(url: str) -> bool:
    return url.startswith("sqlite:")


def check_workers(url: str, workers: int) -> None:
    """Refuse several worker processes on SQLite: it has one writer at a time, and optuna's
    writes from several processes fail with "database is locked"."""
    from pstopt.errors import InputError, Problem

    if is_sqlite(url) and workers > 1:
        raise InputError(
            Problem(
                "--workers",
                None,
                None,
                "SQLite storage takes one writer: use --workers 1, or the "
                "journal file (the default, DIR/study.journal) or PostgreSQL "
                "for several workers",
                workers,
            )
        )


def study_name(spec, arch: str) -> str:
    return f"{spec.name}:{arch}"


def space_digest(spec, *, catalog_path: bool = False) -> str:
    """Hash of everything that defines the trials (not their number, workers or storage).

    The catalogue enters by the contents of the files the study uses (``input_digests``),
    not by how its folder was spelled: a workspace's study resumes whether it is given as
    ``--catalog ws``, ``--catalog /abs/ws`` or found as the current folder. ``catalog_path``:
    the digest of a store written before that, which hashed the spelling too."""
    import hashlib

    s = spec.search
    data = {
        "vehicle": spec.vehicle,
        "engine": spec.engine,
        "catalog": str(spec.catalog or "") if catalog_path else "",
        "architectures": spec.architectures,
        "units": spec.units,
        "cycles": spec.cycles,
        "objectives": spec.objectives,
        "constraints": spec.constraints,
        "variables": {k: [v.low, v.high, v.step] for k, v in sorted(spec.variables.items())},
        "topologies": spec.topologies,
        "rules": spec.planetary_rules,
        "sampler": [s.sampler, s.seed, s.batch]
        + ([s.inner, s.inner_generations] if s.inner != "none" else []),
        # how coordinates decode (2: the PST's gears and i_o look ahead so that no later
        # interval is empty); a store of another decoding is refused, not mixed
        "decoding": 2,
    }
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


#: User attribute of each architecture's optuna study: per input of the study, the digest of
#: its contents (:func:`pstopt.studies.study.input_digests`).
INPUTS_ATTR = "input_digests"


def changed_inputs(stored: dict, now: dict) -> list[str]:
    """The inputs whose contents differ between two digest maps (added or removed count)."""
    return sorted(k for k in set(stored) | set(now) if stored.get(k) != now.get(k))


def create_studies(
    spec, storage, *, inputs: dict | None = None, notices: list | None = None, rescore: bool = False
) -> dict:
    """Create (or load) the optuna study of each architecture; the parent does this once.

    ``inputs``: the digest of each input's contents (:func:`study.input_digests`), recorded
    on a new study and compared on an existing one. Raises :class:`InputError` when the
    storage holds a study of that name with a different design space, or (unless
    ``rescore``) scored on inputs whose contents changed since: the message names them. A
    store written before the digests were kept records them, with one line in ``notices``.
    """
    import optuna

    from pstopt.errors import InputError, Problem

    digest = space_digest(spec)
    studies = {}
    changed: set[str] = set()
    for arch in spec.architectures:
        study = optuna.create_study(
            study_name=study_name(spec, arch),
            storage=storage,
            directions=["minimize"] * len(spec.objectives),
            load_if_exists=True,
        )
        stored = study.user_attrs.get("space_digest")
        if stored is None:
            study.set_user_attr("space_digest", digest)
            study.set_user_attr("objectives", list(spec.objectives))
            study.set_user_attr("architecture", arch)
            study.set_user_attr("study_file", spec.text)
        elif stored not in (digest, space_digest(spec, catalog_path=True)):
            raise InputError(
                Problem(
                    str(spec.path),
                    None,
                    None,
                    f"the storage already holds study {study.study_name!r} with "
                    "a different design space, objectives or sampler; use a new "
                    "--out folder or --storage",
                )
            )
        if inputs is not None:
            held = study.user_attrs.get(INPUTS_ATTR)
            if held is None:
                if stored is not None and notices is not None and not notices:
                    notices.append(
                        "the store was written before it recorded its inputs' "
                        "digests: resumed as it is, its inputs recorded from now on"
                    )
                study.set_user_attr(INPUTS_ATTR, inputs)
            elif held != inputs:
                changed |= set(changed_inputs(held, inputs))
        studies[arch] = study
    if changed and not rescore:
        raise InputError(
            Problem(
                str(spec.path),
                None,
                None,
                "the store's trials were scored on other contents of: "
                + ", ".join(sorted(changed))
                + "; to go on, run into a new "
                "results folder (--out DIR), or re-score the finished trials "
                "on the new inputs (--rescore)",
            )
        )
    return studies


#: Attempts at one storage write that the database server aborted (optuna tries its own trial
#: creation as often, for the same reason: deadlocks between hosts).
TRANSIENT_ATTEMPTS = 5
#: The longest pause before the next attempt, drawn uniformly from [0, this]. [s]
TRANSIENT_PAUSE_S = 1.0


def retry_transient(write, *args, **kwargs):
    """``write(*args, **kwargs)``, done again (at most :data:`TRANSIENT_ATTEMPTS` times in all,
    after a random pause) where a database server aborted its transaction: optuna's
    ``StorageInternalError`` raised over an SQLAlchemy ``OperationalError`` (a deadlock between
    hosts, a lock timeout, a dropped connection). optuna rolled the transaction back, so the
    write is done once. Anything else is raised at once."""
    import random

    from optuna.exceptions import StorageInternalError

    for attempt in range(1, TRANSIENT_ATTEMPTS + 1):
        try:
            return write(*args, **kwargs)
        except StorageInternalError as exc:
            if attempt == TRANSIENT_ATTEMPTS or not _operational(exc.__cause__):
                raise
            time.sleep(random.random() * TRANSIENT_PAUSE_S)
    raise AssertionError("not reached")


def _operational(cause) -> bool:
    try:
        from sqlalchemy.exc import OperationalError
    except ImportError:  # no RDB storage in this process
        return False
    return isinstance(cause, OperationalError)


def worker_mark() -> str:
    """``host:pid`` of this process, stored on each trial when it is asked."""
    return f"{socket.gethostname()}:{os.getpid()}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def may_be_running(trial) -> bool:
    """Whether a RUNNING trial may still be finished by its worker: marked, and not by a dead
    process of this host (an unmarked trial was killed while being asked)."""
    mark = trial.user_attrs.get("worker")
    if mark is None or mark == REPAIRED_MARK:
        return False
    mark_host, _, pid = mark.rpartition(":")
    return not (mark_host == socket.gethostname() and pid.isdigit() and not _alive(int(pid)))


def stale_trials(study, *, now: float | None = None) -> list:
    """RUNNING trials whose worker is gone: a dead process of this host, unmarked and old, or
    set back to running by a journal repair."""
    from optuna.trial import TrialState

    host = socket.gethostname()
    now = time.time() if now is None else now
    stale = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        mark = trial.user_attrs.get("worker")
        if mark == REPAIRED_MARK:
            stale.append(trial)
            continue
        if mark is None:
            started = trial.datetime_start.timestamp() if trial.datetime_start else 0.0
            if now - started > UNMARKED_STALE_S:
                stale.append(trial)
            continue
        mark_host, _, pid = mark.rpartition(":")
        if mark_host == host and pid.isdigit() and not _alive(int(pid)):
            stale.append(trial)
    return stale
