"""Scale-out against a real PostgreSQL server: two `pstopt study run` processes standing for two
hosts (each its own --out) fill one study; one is SIGKILLed mid-run and started again.

The fixture starts a throw-away server (initdb into a temporary folder, listening only on
127.0.0.1 at a free port, as the ``postgres`` user when run as root) and removes it afterwards.
Without PostgreSQL the test skips locally; under CI (``CI=true``) it fails instead.
"""

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from conftest import skip_or_fail

from pstopt.studies.study import STUDIES_DIR

SMALL = STUDIES_DIR / "small-pst.toml"
PG_BIN_DIRS = sorted(Path("/usr/lib/postgresql").glob("*/bin"), reverse=True)


def _unavailable(why: str):
    skip_or_fail(f"PostgreSQL server needed: {why}")


def _pg_tool(name: str) -> str | None:
    for d in PG_BIN_DIRS:
        if (d / name).exists():
            return str(d / name)
    return shutil.which(name)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: The throw-away server's log, by URL: its errors are added to a failed test's message.
SERVER_LOGS: dict[str, Path] = {}


def server_errors(url: str) -> str:
    """The server log's ERROR, DETAIL and STATEMENT lines (the last 30): what a client's
    "An exception is raised during the commit" was on the server's side."""
    log = SERVER_LOGS.get(url)
    if log is None or not log.exists():
        return ""
    lines = [
        line
        for line in log.read_text(errors="replace").splitlines()
        if any(tag in line for tag in ("ERROR:", "DETAIL:", "STATEMENT:", "HINT:"))
    ]
    return "\nserver log:\n" + "\n".join(lines[-30:]) if lines else ""


@pytest.fixture(scope="module")
def pg_url():
    """``postgresql+psycopg://`` URL of a fresh database on a throw-away local server."""
    try:
        import psycopg  # noqa: F401  (the driver SQLAlchemy needs for postgresql+psycopg)
    except ImportError:
        _unavailable("psycopg is not installed (pip install 'pstopt[postgres]')")
    initdb, pg_ctl = _pg_tool("initdb"), _pg_tool("pg_ctl")
    if not initdb or not pg_ctl:
        _unavailable("initdb/pg_ctl not found (apt-get install postgresql)")
    root = Path(tempfile.mkdtemp(prefix="pstopt-pg-"))  # not under pytest's root-only tmp
    data = root / "data"
    as_user = []
    if os.geteuid() == 0:  # initdb refuses to run as root
        as_user = ["runuser", "-u", "postgres", "--"]
        shutil.chown(root, "postgres")
        os.chmod(root, 0o700)
    port = _free_port()

    def run(*cmd):
        return subprocess.run([*as_user, *cmd], capture_output=True, text=True, timeout=120)

    r = run(initdb, "-D", str(data), "-U", "pstopt", "--auth=trust", "-E", "UTF8")
    if r.returncode:
        _unavailable(f"initdb failed: {r.stderr.strip()[-300:]}")
    r = run(
        pg_ctl,
        "-D",
        str(data),
        "-l",
        str(root / "server.log"),
        "-w",
        "-t",
        "60",
        "-o",
        f"-k {root} -h 127.0.0.1 -p {port} -c fsync=off",
        "start",
    )
    if r.returncode:
        log = (root / "server.log").read_text() if (root / "server.log").exists() else ""
        _unavailable(f"pg_ctl start failed: {r.stderr.strip()[-300:]} {log[-300:]}")
    try:
        import psycopg

        with psycopg.connect(
            f"host=127.0.0.1 port={port} user=pstopt dbname=postgres", autocommit=True
        ) as conn:
            conn.execute("CREATE DATABASE pstopt")
        url = f"postgresql+psycopg://pstopt@127.0.0.1:{port}/pstopt"
        SERVER_LOGS[url] = root / "server.log"
        yield url
    finally:
        run(pg_ctl, "-D", str(data), "-m", "immediate", "-w", "stop")
        shutil.rmtree(root, ignore_errors=True)


def _cmd(url, out, trials):
    return [
        sys.executable,
        "-m",
        "pstopt.cli",
        "study",
        "run",
        str(SMALL),
        "--trials",
        str(trials),
        "--storage",
        url,
        "--out",
        str(out),
        "--no-progress",
    ]


def _finished(url):
    import optuna
    from optuna.trial import TrialState

    from pstopt.studies.storage import open_rdb

    try:  # pstopt's opener: table set-up under the hosts' advisory lock
        study = optuna.load_study(study_name="small-pst:pst-oc-paper", storage=open_rdb(url))
    except KeyError:  # the study not created yet (any other error is the test's failure)
        return 0
    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)))


def test_two_hosts_one_killed_and_restarted(pg_url, tmp_path):
    import optuna
    import pandas as pd
    from optuna.trial import TrialState

    total = 256
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    t0 = time.perf_counter()
    a = subprocess.Popen(
        _cmd(pg_url, tmp_path / "host-a", total),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    b = subprocess.Popen(
        _cmd(pg_url, tmp_path / "host-b", total),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    while _finished(pg_url) < 64 and time.time() < deadline:
        assert b.poll() is None, b.stderr.read() + server_errors(pg_url)
        time.sleep(0.1)
    os.kill(b.pid, signal.SIGKILL)  # host B dies mid-run
    b.wait()
    before = {
        t.number: (t.params, t.values)
        for t in optuna.load_study(study_name="small-pst:pst-oc-paper", storage=pg_url).get_trials(
            deepcopy=True, states=(TrialState.COMPLETE, TrialState.PRUNED)
        )
    }
    assert 64 <= len(before) < total
    b2 = subprocess.run(
        _cmd(pg_url, tmp_path / "host-b", total),
        env=env,
        capture_output=True,
        text=True,
        timeout=400,
    )
    out_a, err_a = a.communicate(timeout=400)
    seconds = time.perf_counter() - t0
    assert a.returncode == 0, err_a + server_errors(pg_url)
    assert b2.returncode == 0, b2.stderr + server_errors(pg_url)

    study = optuna.load_study(study_name="small-pst:pst-oc-paper", storage=pg_url)
    trials = study.get_trials(deepcopy=True)
    finished = [t for t in trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
    assert len(finished) == total
    numbers = [t.number for t in trials]
    assert len(numbers) == len(set(numbers))  # no trial numbered twice
    now = {t.number: (t.params, t.values) for t in finished}
    assert all(now.get(n) == rec for n, rec in before.items())  # no finished trial lost
    # Nothing left running but, at most, the one trial the kill caught between its creation and
    # its worker mark (it never counts; a run a minute later tells it FAIL).
    running = [t for t in trials if t.state == TrialState.RUNNING]
    assert len(running) <= 1 and all("worker" not in t.user_attrs for t in running)
    for host in ("host-a", "host-b"):  # each host wrote the whole study
        frame = pd.read_csv(tmp_path / host / "trials.csv")
        assert len(frame) == total and frame["trial"].is_unique
    print(
        f"\ntwo hosts on PostgreSQL: {total} trials in {seconds:.1f} s "
        f"({total / seconds:.1f} trials/s, one host killed and restarted)"
    )


def test_a_write_the_server_aborted_is_done_again_and_anything_else_raised(monkeypatch):
    """storage.retry_transient: a deadlock (optuna's StorageInternalError over SQLAlchemy's
    OperationalError) is tried again, at most TRANSIENT_ATTEMPTS times in all; another error
    at once."""
    from optuna.exceptions import StorageInternalError
    from sqlalchemy.exc import IntegrityError, OperationalError

    from pstopt.studies import storage as st

    monkeypatch.setattr(st, "TRANSIENT_PAUSE_S", 0.0)

    def aborted(cause_type):
        try:
            raise cause_type("UPDATE trials ...", {}, Exception("deadlock detected"))
        except cause_type as cause:
            try:
                raise StorageInternalError("An exception is raised during the commit") from cause
            except StorageInternalError as exc:
                return exc

    calls = []

    def write(value, fail):
        calls.append(value)
        if len(calls) <= fail:
            raise aborted(OperationalError)
        return value

    assert st.retry_transient(write, 7, fail=st.TRANSIENT_ATTEMPTS - 1) == 7
    assert calls == [7] * st.TRANSIENT_ATTEMPTS
    calls.clear()
    with pytest.raises(StorageInternalError):
        st.retry_transient(write, 7, fail=st.TRANSIENT_ATTEMPTS)
    assert len(calls) == st.TRANSIENT_ATTEMPTS
    calls.clear()

    def other():
        calls.append(1)
        raise aborted(IntegrityError)

    with pytest.raises(StorageInternalError):
        st.retry_transient(other)
    assert calls == [1]


def test_an_internal_error_names_its_cause_in_its_one_line(monkeypatch, capsys):
    """A bug's one line says what raised beneath it (an optuna storage error says little)."""
    from pstopt import cli
    from pstopt.cli import main

    def broken(args):
        try:
            raise ValueError("deadlock detected\nDETAIL: Process 1 waits for ShareLock")
        except ValueError as cause:
            raise RuntimeError("An exception is raised during the commit") from cause

    module = next(m for m in cli.COMMANDS if m.__name__.endswith(".size"))
    monkeypatch.setattr(module, "run", broken)
    assert main(["size"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line == (
        "internal error: RuntimeError: An exception is raised during the commit; "
        "caused by ValueError: deadlock detected (rerun with --debug for a traceback)"
    )


def test_without_the_driver_a_postgresql_url_says_what_to_install(tmp_path):
    """psycopg hidden from the process (as on a machine without the postgres extra)."""
    code = (
        "import sys; sys.modules['psycopg'] = None; from pstopt.cli import main; "
        f"sys.exit(main(['study', 'run', {str(SMALL)!r}, '--trials', '8', '--storage', "
        f"'postgresql://pstopt:secret@127.0.0.1:9/pstopt', '--out', {str(tmp_path)!r}, "
        "'--no-progress']))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert "pip install 'pstopt[postgres]'" in line and "secret" not in line


def test_hosts_opening_a_new_database_at_once_do_not_collide(pg_url):
    """optuna creates its tables on first use without a lock: processes doing that at the same
    instant collided in PostgreSQL's catalogue (IntegrityError, sqlalche.me/e/21/gkpj) about
    one time in five before the set-up took an advisory lock."""
    import psycopg

    base, _, _ = pg_url.rpartition("/")
    code = (
        "import sys; from pstopt.studies import storage as st; "
        "from pstopt.studies.study import load_study; "
        f"st.create_studies(load_study({str(SMALL)!r}), st.open_storage(sys.argv[1]))"
    )
    conninfo = base.replace("postgresql+psycopg://", "postgresql://") + "/postgres"
    for k in range(4):
        with psycopg.connect(conninfo, autocommit=True) as conn:
            conn.execute(f"CREATE DATABASE fresh{k}")
        procs = [
            subprocess.Popen(
                [sys.executable, "-c", code, f"{base}/fresh{k}"], stderr=subprocess.PIPE, text=True
            )
            for _ in range(3)
        ]
        for p in procs:
            _, err = p.communicate(timeout=300)
            assert p.returncode == 0, err[-2000:]
