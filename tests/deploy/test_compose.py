"""docker-compose.yml and the Dockerfile are checked by reading (no Docker engine here)."""

from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

import yaml

from controller.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]


def test_compose_services_build_from_files_in_the_repository() -> None:
    doc = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = doc["services"]
    assert services, "no services"
    for name, service in services.items():
        assert "build" in service or "image" in service, name
        if "build" in service:
            build = service["build"]
            context = ROOT / build["context"]
            assert context.is_dir(), f"{name}: build context missing"
            assert (context / build.get("dockerfile", "Dockerfile")).is_file(), name
        for dep in service.get("depends_on", []):
            assert dep in services, f"{name} depends on unknown service {dep}"
        for volume in service.get("volumes", []):
            named = volume.split(":")[0]
            if not named.startswith((".", "/")):
                assert named in doc.get("volumes", {}), f"{name}: undeclared volume {named}"


def test_compose_has_server_bench_worker_and_postgresql() -> None:
    services = yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]
    assert services["db"]["image"].startswith("postgres")
    server = services["server"]
    assert server["command"][:2] == ["ddtv", "serve"]
    assert server["environment"]["DDTV_DATABASE_URL"].startswith("postgresql://")
    assert services["bench-sim"]["command"][:2] == ["ddtv", "controller"]
    # the worker's token is the one the server registers for its bench
    bench_env = services["bench-sim"]["environment"]["DDTV_TOKEN"]
    assert server["environment"]["DDTV_BENCHES"] == f"sim-1={bench_env}"


def test_compose_file_is_valid_against_the_compose_schema() -> None:
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "check_jsonschema",
            "--builtin-schema",
            "vendor.compose-spec",
            str(ROOT / "docker-compose.yml"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_commands_are_real_ddtv_commands() -> None:
    """Every command the compose file or the Dockerfile runs parses with the real CLI."""
    doc = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    commands = [s["command"] for s in doc["services"].values() if "command" in s]
    for line in (ROOT / "Dockerfile").read_text().splitlines():
        if line.startswith("CMD "):
            commands.append(yaml.safe_load(line[4:]))
    assert commands
    for command in commands:
        argv = command if isinstance(command, list) else shlex.split(command)
        assert argv[0] == "ddtv"
        build_parser().parse_args(argv[1:])


def test_dockerfile_copies_what_the_package_needs() -> None:
    sources = []
    for line in (ROOT / "Dockerfile").read_text().splitlines():
        if line.startswith("COPY "):
            sources += line.split()[1:-1]
    for path in ("pyproject.toml", "README.md", "controller", "server", "migrations", "frontend"):
        assert path in sources
    for path in sources:
        assert (ROOT / path).exists(), path
