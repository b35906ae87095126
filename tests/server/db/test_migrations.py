"""The Alembic migrations build exactly the schema the models describe, on both databases."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from server.db.base import Base, make_engine
from server.db.migrate import current_revision, upgrade
from server.settings import Settings


def test_migrated_schema_matches_the_models(settings: Settings) -> None:
    settings.data_dir.mkdir(parents=True)
    engine = make_engine(settings.sqlalchemy_url)
    try:
        assert current_revision(engine) is None
        upgrade(engine)
        assert current_revision(engine) == "0004"
        upgrade(engine)  # idempotent: a second start migrates nothing
        with engine.connect() as conn:
            diff = compare_metadata(
                MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata
            )
        assert diff == []
        tables = set(inspect(engine).get_table_names())
        assert {"runs", "run_chunks", "profiles", "profile_versions", "users", "tokens"} <= tables
        assert {"bench_parameter_sets", "bench_parameter_versions", "bench_jobs"} <= tables
    finally:
        engine.dispose()


def test_a_database_at_0001_upgrades_to_the_head_keeping_its_data(settings: Settings) -> None:
    """A database from before the bench jobs (revision 0001, with a profile in it) gains the bench
    parameter sets and jobs (0002), the runs' ``open_loop`` (0003) and the terrains (0004:
    the uploaded terrains, a run's and a schedule group's terrain, a course's terrains) on the
    next start, its rows kept."""
    from alembic import command

    from server.db.migrate import alembic_config

    settings.data_dir.mkdir(parents=True)
    engine = make_engine(settings.sqlalchemy_url)
    try:
        cfg = alembic_config(engine.url.render_as_string(hide_password=False))
        with engine.begin() as conn:
            cfg.attributes["connection"] = conn
            command.upgrade(cfg, "0001")
        with engine.begin() as conn:
            conn.exec_driver_sql(
                "INSERT INTO profiles (name, current_version, builtin, created_at, updated_at)"
                " VALUES ('old', 1, false, CURRENT_TIMESTAMP, CURRENT_TIMESTAMP)"
            )
        assert current_revision(engine) == "0001"
        upgrade(engine)
        assert current_revision(engine) == "0004"
        with engine.connect() as conn:
            names = [r[0] for r in conn.exec_driver_sql("SELECT name FROM profiles")]
        assert names == ["old"]
        assert "bench_jobs" in set(inspect(engine).get_table_names())
        assert "open_loop" in {c["name"] for c in inspect(engine).get_columns("runs")}
        assert "terrains" in set(inspect(engine).get_table_names())
        run_columns = {c["name"] for c in inspect(engine).get_columns("runs")}
        assert {"terrain", "terrain_data"} <= run_columns
        assert "terrain" in {c["name"] for c in inspect(engine).get_columns("schedule_groups")}
        assert "terrains" in {c["name"] for c in inspect(engine).get_columns("cycles")}
    finally:
        engine.dispose()


def test_sqlite_runs_in_wal_mode(sqlite_settings: Settings) -> None:
    sqlite_settings.data_dir.mkdir(parents=True)
    engine = make_engine(sqlite_settings.sqlalchemy_url)
    try:
        with engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    finally:
        engine.dispose()
