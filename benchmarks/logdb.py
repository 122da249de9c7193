"""OMPL benchmark ``.log`` files -> SQLite database in the schema Planner Arena reads.

The project's own converter (the ``ompl==1.7.0`` wheel does not ship OMPL's
``ompl_benchmark_statistics.py``), written from the log grammar documented with
``ompl::tools::Benchmark::saveResultsToStream`` ("The benchmark logfile format") and the
database schema of OMPL's benchmarking documentation.

Log grammar, in short: a preamble (optional ``<lib> version <v>``; ``Experiment <name>``;
optional ``<n> experiment properties`` followed by ``<name> <TYPE> = <value>`` lines;
``Running on <host>``; ``Starting at <date>``; the setup as a ``<<<|`` ... ``|>>>`` block;
optional CPU information as a second block; ``<seed> is the random seed``;
``<t> seconds per run``; ``<m> MB per run``; optional ``<n> runs per planner``;
``<t> seconds spent to collect the data``; optional ``<n> enum type`` and ``name|v0|v1|...``
lines; ``<n> planners``), then per planner: its name, ``<n> common properties`` and that many
``name = value`` lines, ``<n> properties for each run`` and ``name TYPE`` lines, ``<n> runs``
and one line per run of ``value; `` fields, optionally ``<n> progress properties for each run``,
``name TYPE`` lines, ``<n> runs`` and one line per run of ``v,v,...,;`` samples, and ``.``.

Database (tables and columns as Planner Arena expects):

* ``experiments(id, name, totaltime, timelimit, memorylimit, runcount, version, hostname,
  cpuinfo, date, seed, setup, <one column per experiment property>)``
* ``plannerConfigs(id, name, settings)``: one row per distinct (name, settings)
* ``enums(name, value, description)``
* ``runs(id, experimentid, plannerid, <one column per run property>)``
* ``progress(runid, time, <one column per progress property>)``

Property names become column names with spaces replaced by underscores; values that are empty,
``nan`` or ``inf`` are stored as NULL (as OMPL's own script does, which Planner Arena relies
on). The database is written to a temporary file and renamed.
"""

from __future__ import annotations

import errno
import functools
import os
import sqlite3
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from nets.fileio import WriteError, atomic_path

_SQL_TYPES = {
    "INTEGER": "INTEGER",
    "REAL": "REAL",
    "DOUBLE": "REAL",  # BIT*-family properties ("best cost DOUBLE")
    "BOOLEAN": "BOOLEAN",
    "ENUM": "INTEGER",
    "TEXT": "TEXT",
    "STRING": "TEXT",
}


class LogFormatError(ValueError):
    """A log file does not follow OMPL's benchmark log grammar.

    The converter never imports ``lwplan_ompl`` (its package imports OMPL, and logs must convert
    where OMPL is missing). Errors are raised by :func:`_log_format_error`, which makes them
    ``lwplan_ompl.LwplanError`` instances too whenever the plugin is loaded, so a caller that
    catches ``LwplanError`` (the bench CLI: one line, exit 2) catches them.
    """


@functools.cache
def _with_base(base: type[ValueError]) -> type[LogFormatError]:
    return type("LogFormatError", (LogFormatError, base), {"__module__": __name__})


def _log_format_error(message: str) -> LogFormatError:
    """A :class:`LogFormatError`, also a ``LwplanError`` if ``lwplan_ompl`` is loaded."""
    errors = sys.modules.get("lwplan_ompl.errors")
    if errors is None:
        return LogFormatError(message)
    return _with_base(errors.LwplanError)(message)


@dataclass
class PlannerLog:
    """One planner's block of a log.

    Attributes:
        name: e.g. ``geometric_RRTstar``.
        settings: the ``name = value`` lines of its common properties.
        properties: (name, type) of the per-run properties, in column order.
        runs: one list of raw string values per run.
        progress_properties: (name, type) of the progress properties.
        progress: per run, a list of samples, each a list of raw string values.
    """

    name: str
    settings: list[str] = field(default_factory=list)
    properties: list[tuple[str, str]] = field(default_factory=list)
    runs: list[list[str]] = field(default_factory=list)
    progress_properties: list[tuple[str, str]] = field(default_factory=list)
    progress: list[list[list[str]]] = field(default_factory=list)


@dataclass
class ExperimentLog:
    """A parsed log file (one experiment)."""

    name: str
    version: str
    properties: list[tuple[str, str, str]]  # (name, type, value)
    hostname: str
    date: str
    setup: str
    cpuinfo: str | None
    seed: str
    timelimit: float
    memorylimit: float
    runcount: int
    totaltime: float
    enums: list[tuple[str, list[str]]]
    planners: list[PlannerLog]


class _Lines:
    def __init__(self, text: str, source: str) -> None:
        self.lines = text.splitlines()
        self.i = 0
        self.source = source

    def error(self, what: str) -> LogFormatError:
        return _log_format_error(f"{self.source}, line {self.i + 1}: {what}")

    def peek(self) -> str | None:
        return self.lines[self.i] if self.i < len(self.lines) else None

    def next(self, what: str) -> str:
        if self.i >= len(self.lines):
            raise self.error(f"file ends where {what} was expected")
        line = self.lines[self.i]
        self.i += 1
        return line

    def count(self, suffix: str, what: str) -> int:
        line = self.next(what)
        head, _, tail = line.strip().partition(" ")
        if tail != suffix:
            self.i -= 1
            raise self.error(f"expected '<n> {suffix}', got {line!r}")
        try:
            return int(head)
        except ValueError:
            self.i -= 1
            raise self.error(f"expected a count before '{suffix}', got {line!r}") from None

    def optional_count(self, suffix: str) -> int | None:
        line = self.peek()
        if line is None:
            return None
        head, _, tail = line.strip().partition(" ")
        if tail == suffix and head.lstrip("-").isdigit():
            self.i += 1
            return int(head)
        return None

    def block(self, what: str, optional: bool = False) -> str | None:
        line = self.peek()
        if line is None or not line.startswith("<<<|"):
            if optional:
                return None
            raise self.error(f"expected '<<<|' opening the {what}")
        self.i += 1
        out = []
        while True:
            line = self.next(f"'|>>>' closing the {what}")
            if line.startswith("|>>>"):
                return "".join(s + "\n" for s in out)
            out.append(line)

    def value(self, suffix: str, what: str) -> str:
        line = self.next(what).strip()
        if not line.endswith(" " + suffix):
            self.i -= 1
            raise self.error(f"expected '<{what}> {suffix}', got {line!r}")
        return line[: -len(suffix) - 1].strip()


def _prop_decl(line: str, where: _Lines) -> tuple[str, str]:
    parts = line.strip().rsplit(" ", 1)
    if len(parts) != 2 or not parts[0]:
        raise where.error(f"expected '<property name> <TYPE>', got {line!r}")
    return parts[0], parts[1]


def parse_log(path: str | Path) -> ExperimentLog:
    """Parse one OMPL benchmark log file.

    Raises:
        LogFormatError: unreadable file or one that breaks the grammar (with the line number).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise _log_format_error(f"cannot read log {path}: {exc}") from None
    return parse_log_text(text, str(path))


def parse_log_text(text: str, source: str = "<log>") -> ExperimentLog:
    """Parse the text of a log file (see :func:`parse_log`)."""
    f = _Lines(text, source)
    first = f.peek() or ""
    words = first.split()
    version = "OMPL 0.0.0"
    if len(words) >= 3 and words[1] == "version":
        version = f"{words[0]} {words[-1]}"
        f.i += 1
    line = f.next("'Experiment <name>'")
    if not line.startswith("Experiment "):
        f.i -= 1
        raise f.error(f"expected 'Experiment <name>', got {line!r}")
    name = line[len("Experiment ") :].strip()
    props: list[tuple[str, str, str]] = []
    n = f.optional_count("experiment properties")
    for _ in range(n or 0):
        line = f.next("an experiment property")
        decl, sep, value = line.partition(" = ")
        if not sep:
            f.i -= 1
            raise f.error(f"expected '<name> <TYPE> = <value>', got {line!r}")
        pname, ptype = _prop_decl(decl, f)
        props.append((pname, ptype, value.strip()))
    line = f.next("'Running on <host>'")
    if not line.startswith("Running on "):
        f.i -= 1
        raise f.error(f"expected 'Running on <host>', got {line!r}")
    hostname = line[len("Running on ") :].strip()
    line = f.next("'Starting at <date>'")
    if not line.startswith("Starting at "):
        f.i -= 1
        raise f.error(f"expected 'Starting at <date>', got {line!r}")
    date = line[len("Starting at ") :].strip()
    setup = f.block("setup") or ""
    cpuinfo = f.block("CPU information", optional=True)
    seed = f.value("is the random seed", "seed")
    try:
        timelimit = float(f.value("seconds per run", "time limit"))
        memorylimit = float(f.value("MB per run", "memory limit"))
    except ValueError:
        f.i -= 1
        raise f.error("time or memory limit is not a number") from None
    runcount = f.optional_count("runs per planner")
    try:
        totaltime = float(f.value("seconds spent to collect the data", "total time"))
    except ValueError:
        f.i -= 1
        raise f.error("total time is not a number") from None
    enums: list[tuple[str, list[str]]] = []
    n_enums = f.optional_count("enum type")
    if n_enums is None:
        n_enums = f.optional_count("enum types")
    for _ in range(n_enums or 0):
        parts = f.next("an enum line").split("|")
        enums.append((parts[0], parts[1:]))
    n_planners = f.count("planners", "the planner count")
    planners = [_parse_planner(f) for _ in range(n_planners)]
    return ExperimentLog(
        name,
        version,
        props,
        hostname,
        date,
        setup,
        cpuinfo,
        seed,
        timelimit,
        memorylimit,
        -1 if runcount is None else runcount,
        totaltime,
        enums,
        planners,
    )


def _parse_planner(f: _Lines) -> PlannerLog:
    p = PlannerLog(f.next("a planner name").strip())
    for _ in range(f.count("common properties", "the common property count")):
        p.settings.append(f.next("a common property"))
    for _ in range(f.count("properties for each run", "the run property count")):
        p.properties.append(_prop_decl(f.next("a run property"), f))
    n_runs = f.count("runs", "the run count")
    for _ in range(n_runs):
        line = f.next("a run")
        values = line.split("; ")
        if values and values[-1].strip() == "":
            values = values[:-1]
        if len(values) != len(p.properties):
            f.i -= 1
            raise f.error(f"run has {len(values)} values for {len(p.properties)} properties")
        p.runs.append([v.strip() for v in values])
    line = f.next("'.' or progress properties")
    if line.strip() != ".":
        f.i -= 1
        n_prog = f.count("progress properties for each run", "the progress property count")
        for _ in range(n_prog):
            p.progress_properties.append(_prop_decl(f.next("a progress property"), f))
        n_prog_runs = f.count("runs", "the progress run count")
        for _ in range(n_prog_runs):
            line = f.next("a progress line").strip()
            samples = []
            for chunk in line.split(";"):
                if not chunk:
                    continue
                vals = chunk.split(",")
                if vals and vals[-1] == "":
                    vals = vals[:-1]
                if len(vals) != n_prog:
                    f.i -= 1
                    raise f.error(f"progress sample has {len(vals)} values for {n_prog} properties")
                samples.append(vals)
            p.progress.append(samples)
        line = f.next("'.' closing the planner")
        if line.strip() != ".":
            f.i -= 1
            raise f.error(f"expected '.' closing planner {p.name}, got {line!r}")
    return p


# ------------------------------------------------------------------ values
def column_name(prop: str) -> str:
    """Property name -> column name (spaces become underscores)."""
    return "_".join(prop.split())


def convert_value(raw: str, typ: str):
    """Raw log text -> SQLite value: NULL for empty/nan/inf, int for INTEGER/BOOLEAN/ENUM,
    float for REAL/DOUBLE, the text otherwise."""
    s = raw.strip()
    if s == "" or s.lower() in ("nan", "-nan", "inf", "-inf"):
        return None
    t = typ.upper()
    try:
        if t in ("INTEGER", "ENUM"):
            return int(s) if s.lstrip("-").isdigit() else int(float(s))
        if t == "BOOLEAN":
            return (
                1
                if s.lower() in ("1", "true")
                else 0
                if s.lower() in ("0", "false")
                else int(float(s))
            )
        if t in ("REAL", "DOUBLE"):
            return float(s)
    except ValueError:
        return s
    return s


# ------------------------------------------------------------------ database
_SCHEMA = """
CREATE TABLE experiments (id INTEGER PRIMARY KEY AUTOINCREMENT, name VARCHAR(512),
    totaltime REAL, timelimit REAL, memorylimit REAL, runcount INTEGER, version VARCHAR(128),
    hostname VARCHAR(1024), cpuinfo TEXT, date DATETIME, seed VARCHAR(24), setup TEXT);
CREATE TABLE plannerConfigs (id INTEGER PRIMARY KEY AUTOINCREMENT, name VARCHAR(512) NOT NULL,
    settings TEXT);
CREATE TABLE enums (name VARCHAR(512), value INTEGER, description TEXT, PRIMARY KEY (name, value));
CREATE TABLE runs (id INTEGER PRIMARY KEY AUTOINCREMENT, experimentid INTEGER, plannerid INTEGER,
    FOREIGN KEY (experimentid) REFERENCES experiments(id) ON DELETE CASCADE,
    FOREIGN KEY (plannerid) REFERENCES plannerConfigs(id) ON DELETE CASCADE);
CREATE TABLE progress (runid INTEGER, time REAL, PRIMARY KEY (runid, time),
    FOREIGN KEY (runid) REFERENCES runs(id) ON DELETE CASCADE);
"""


def _q(ident: str) -> str:
    return '"' + ident.replace('"', '""') + '"'


def _ensure_columns(c: sqlite3.Cursor, table: str, cols: Iterable[tuple[str, str]]) -> None:
    have = {row[1] for row in c.execute(f"PRAGMA table_info({table})")}
    for name, typ in cols:
        if name not in have:
            c.execute(
                f"ALTER TABLE {table} ADD COLUMN {_q(name)} {_SQL_TYPES.get(typ.upper(), typ)}"
            )
            have.add(name)


#: The fixed columns of the ``experiments`` table (besides ``id``), in OMPL's order.
EXPERIMENT_COLUMNS = (
    "name",
    "totaltime",
    "timelimit",
    "memorylimit",
    "runcount",
    "version",
    "hostname",
    "cpuinfo",
    "date",
    "seed",
    "setup",
)


def _insert_experiment(c: sqlite3.Cursor, e: ExperimentLog) -> None:
    _ensure_columns(c, "experiments", [(column_name(n), t) for n, t, _ in e.properties])
    cols = list(EXPERIMENT_COLUMNS)
    vals = [
        e.name,
        e.totaltime,
        e.timelimit,
        e.memorylimit,
        e.runcount,
        e.version,
        e.hostname,
        e.cpuinfo,
        e.date,
        e.seed,
        e.setup,
    ]
    for n, t, v in e.properties:
        cols.append(column_name(n))
        vals.append(convert_value(v, t))
    c.execute(
        f"INSERT INTO experiments ({','.join(map(_q, cols))}) VALUES ({','.join('?' * len(vals))})",
        vals,
    )
    exp_id = c.lastrowid
    for ename, values in e.enums:
        for k, desc in enumerate(values):
            c.execute("INSERT OR IGNORE INTO enums VALUES (?,?,?)", (ename, k, desc))
    for p in e.planners:
        settings = "".join(s + "\n;" for s in p.settings)
        row = c.execute(
            "SELECT id FROM plannerConfigs WHERE name=? AND settings=?", (p.name, settings)
        ).fetchone()
        if row is None:
            c.execute(
                "INSERT INTO plannerConfigs (name, settings) VALUES (?,?)", (p.name, settings)
            )
            pid = c.lastrowid
        else:
            pid = row[0]
        pcols = [column_name(n) for n, _ in p.properties]
        _ensure_columns(c, "runs", zip(pcols, (t for _, t in p.properties), strict=True))
        sql = (
            f"INSERT INTO runs (experimentid, plannerid, {','.join(map(_q, pcols))}) "
            f"VALUES ({','.join('?' * (len(pcols) + 2))})"
        )
        run_ids = []
        for values in p.runs:
            conv = [convert_value(v, t) for v, (_, t) in zip(values, p.properties, strict=True)]
            c.execute(sql, [exp_id, pid, *conv])
            run_ids.append(c.lastrowid)
        if p.progress_properties:
            gcols = [column_name(n) for n, _ in p.progress_properties]
            _ensure_columns(
                c,
                "progress",
                [
                    (g, t)
                    for g, (_, t) in zip(gcols, p.progress_properties, strict=True)
                    if g != "time"
                ],
            )
            psql = (
                f"INSERT OR IGNORE INTO progress (runid, {','.join(map(_q, gcols))}) "
                f"VALUES ({','.join('?' * (len(gcols) + 1))})"
            )
            for rid, samples in zip(run_ids, p.progress, strict=False):
                for vals in samples:
                    conv = [
                        convert_value(v, t)
                        for v, (_, t) in zip(vals, p.progress_properties, strict=True)
                    ]
                    c.execute(psql, [rid, *conv])


def logs_to_db(logs: Iterable[str | Path], db_path: str | Path) -> Path:
    """Convert log files into a new database (replacing ``db_path`` atomically).

    Raises:
        LogFormatError: a log breaks the grammar (nothing is written then).
        nets.fileio.WriteError: the disk filled up (SQLite's "database or disk is full";
            nothing is written then either).
    """
    db_path = Path(db_path)
    parsed = [parse_log(p) for p in logs]
    with atomic_path(db_path) as tmp:
        conn = sqlite3.connect(tmp)
        try:
            c = conn.cursor()
            c.execute("PRAGMA foreign_keys = ON")
            c.executescript(_SCHEMA)
            for e in parsed:
                _insert_experiment(c, e)
            conn.commit()
        except sqlite3.OperationalError as exc:
            if "full" not in str(exc):
                raise
            reason = f"{os.strerror(errno.ENOSPC)} (SQLite: {exc})"
            raise WriteError(errno.ENOSPC, reason, os.fspath(db_path)) from None
        finally:
            conn.close()
    return db_path


def read_runs(db_path: str | Path) -> list[dict]:
    """Every run of a database joined with its experiment and planner names.

    Returns:
        One dict per run: the ``runs`` columns plus ``experiment`` (name) and ``planner``
        (name), and every experiment-property column prefixed ``exp_``.
    """
    conn = sqlite3.connect(str(db_path))
    conn.row_factory = sqlite3.Row
    try:
        base = {"id", *EXPERIMENT_COLUMNS}
        exp_cols = [
            r[1] for r in conn.execute("PRAGMA table_info(experiments)") if r[1] not in base
        ]
        sel = ", ".join(f"e.{_q(c)} AS {_q('exp_' + c)}" for c in exp_cols)
        rows = conn.execute(
            "SELECT r.*, e.name AS experiment, e.timelimit AS exp_timelimit, e.runcount AS exp_runcount, "
            "p.name AS planner"
            + (", " + sel if sel else "")
            + " FROM runs r JOIN experiments e ON r.experimentid = e.id "
            "JOIN plannerConfigs p ON r.plannerid = p.id ORDER BY r.id"
        ).fetchall()
        return [dict(r) for r in rows]
    finally:
        conn.close()


def read_progress(db_path: str | Path) -> list[dict]:
    """Every progress sample joined with its run's planner and experiment names."""
    conn = sqlite3.connect(str(db_path))
    conn.row_factory = sqlite3.Row
    try:
        rows = conn.execute(
            "SELECT g.*, p.name AS planner, e.name AS experiment FROM progress g "
            "JOIN runs r ON g.runid = r.id JOIN plannerConfigs p ON r.plannerid = p.id "
            "JOIN experiments e ON r.experimentid = e.id ORDER BY g.runid, g.time"
        ).fetchall()
        return [dict(r) for r in rows]
    finally:
        conn.close()


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.logdb LOG... -d DB``: convert logs (exit 2 on a bad log)."""
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.logdb",
        description="Convert OMPL benchmark .log files into a Planner Arena "
        "SQLite database (replaces the database).",
    )
    ap.add_argument("logs", nargs="+", help="OMPL benchmark .log files")
    ap.add_argument(
        "-d", "--database", default="benchmark.db", help="output database (default benchmark.db)"
    )
    args = ap.parse_args(argv)
    try:
        out = Path(args.database)
        if not out.parent.is_dir():
            raise LogFormatError(f"cannot write {out}: folder {out.parent} does not exist")
        logs_to_db(args.logs, out)
    except LogFormatError as exc:
        print(f"logdb: error: {exc}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
