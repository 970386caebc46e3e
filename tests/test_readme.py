"""Every shell example in the README is checked: parsed by the real command-line code, and the main
ones run for real.

The commands come from the README's ```bash blocks and from inline code spans that are a skein
command with options and no placeholder (``HOST``, ``DIR``, ``…``). Each one is split at ``&&``,
``;``, ``&`` and ``|`` and checked by the program's own parser and validation — the functions
``main`` runs before it starts anything (``gcs.cli.parse_options``, ``vehicle_sim.cli.configure``
including resolving ``--gcs`` hosts, the offline simulator's parser and scenario loader), so a flag
the README shows that the program would refuse fails here. Why not run them all: most are
long-running (a vehicle, a station waiting for vehicles, a TUI) or fly a 250 s scenario; the two
that every user runs first — ``gcs --headless --spawn`` and ``python -m formation
configs/paper.toml --out out/paper`` — are run for real below (e2e), with a short duration, free
ports and a temporary output directory. A command this test does not know fails it, so a new
README example needs a rule here.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import logging
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
PLACEHOLDER = re.compile(r"…|\.\.\.|\b[A-Z]{3,}\b")
PROGRAM = re.compile(r"^(\.venv/bin/)?(vehicle_sim|gcs|python3? -m formation|mavproxy\.py)\s+-")

# Not run and not parsed, and why (each still has to be what the README says it is).
INSTALL = ("python3 -m venv .venv", ".venv/bin/pip install -q -e .[fast]")  # the test runs inside that install
EXTERNAL = ("mavproxy.py",)  # another project's program: its options are its own


def _bash_blocks(text: str) -> list[str]:
    return re.findall(r"```bash\n(.*?)```", text, flags=re.S)


def _inline_examples(text: str) -> list[str]:
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    return [m for m in re.findall(r"`([^`\n]+)`", prose) if PROGRAM.match(m) and not PLACEHOLDER.search(m)]


def _commands(line: str) -> Iterator[list[str]]:
    """One shell line -> its simple commands (argv lists), split at && ; & |, comments dropped."""
    lex = shlex.shlex(line, posix=True, punctuation_chars="&;|")
    lex.whitespace_split = True
    lex.commenters = "#"
    argv: list[str] = []
    for tok in lex:
        if tok and set(tok) <= set("&;|"):
            if argv:
                yield argv
            argv = []
        else:
            argv.append(tok)
    if argv:
        yield argv


def readme_commands() -> list[list[str]]:
    out = []
    for block in _bash_blocks(README):
        for line in block.splitlines():
            out.extend(_commands(line))
    for span in _inline_examples(README):
        out.extend(_commands(span))
    return out


@pytest.fixture
def keep_logging() -> Iterator[None]:
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)


# The README's own secret files (users, credentials, certificates, keys): placeholders of the right form.
PLACEHOLDER_FILES = {"--bus-users": "ops:x\nviewer:y\ngcs:z\n", "--bus-credentials": "ops:x\n", "--bus-tls-ca": "",
                     "--bus-tls-cert": "", "--bus-tls-key": "", "--signing-key-file": "a passphrase\n"}


def _placeholder_files(args: list[str], tmp_path: Path) -> None:
    for i, a in enumerate(args[:-1]):
        if a in PLACEHOLDER_FILES and not (ROOT / args[i + 1]).exists():
            f = tmp_path / Path(args[i + 1]).name
            f.write_text(PLACEHOLDER_FILES[a])
            args[i + 1] = str(f)


def _check(argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """Check one README command with the program's own parsing; returns what was done (for the report)."""
    env = {}
    while argv and re.match(r"^[A-Z_][A-Z0-9_]*=", argv[0]):  # VAR=value command ...
        name, _, value = argv.pop(0).partition("=")
        env[name] = value
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    text = " ".join(argv)
    prog = argv[0].removeprefix(".venv/bin/")
    if text in INSTALL:
        return "install step (not run)"
    if prog in EXTERNAL:
        return "another program (not run)"
    if prog == ".ci/run":
        assert (ROOT / ".ci" / "run").stat().st_mode & 0o111, ".ci/run is not executable"
        return "CI (not run: it runs this test suite)"
    if prog in ("python", "python3") and argv[1:3] == ["-m", "pytest"]:
        return "this test suite (not run)"
    if prog in ("python", "python3") and argv[1] == "-m" and argv[2].startswith("tests.bench."):
        importlib.import_module(argv[2])  # its imports resolve as the README runs it (from the repository)
        return "benchmark (imported, not run: minutes long, prints figures)"
    if prog in ("python", "python3") and argv[1:3] == ["-m", "formation"]:
        from formation.__main__ import _parser
        from formation.scenario import load_scenario

        args = _parser().parse_args(argv[3:])
        load_scenario(ROOT / args.config)
        return "parsed, scenario loaded"
    if prog in ("python", "python3") and argv[1:3] == ["-m", "gcs.shell.linkem"]:
        from gcs.shell.linkem import build_parser as linkem_parser

        linkem_parser().parse_args(argv[3:])
        return "parsed (the link emulator: a long-running proxy)"
    if prog == "vehicle_sim":
        from vehicle_sim.cli import configure

        _placeholder_files(argv, tmp_path)
        configure(argv[1:])
        return "parsed (configure: flags, parameters, --gcs resolved)"
    if prog == "gcs" and argv[1:2] == ["tui"]:
        from gcs.tui.__main__ import build_parser

        build_parser().parse_args(argv[2:])
        return "parsed (gcs tui)"
    if prog == "gcs" and argv[1:2] == ["router"]:
        from gcs.bus.router import auth_from_arguments, router_config
        from gcs.bus.router import build_parser as router_parser

        rest = list(argv[2:])
        _placeholder_files(rest, tmp_path)
        args = router_parser().parse_args(rest)
        router_config(args.listen or [], args.connect, fleet=args.fleet, auth=auth_from_arguments(args))
        return "parsed (gcs router: long-running)"
    if prog == "gcs" and argv[1:2] == ["rebuild"]:
        from gcs.shell.rebuild import build_parser as rebuild_parser

        rebuild_parser().parse_args(argv[2:])
        return "parsed (gcs rebuild)"
    if prog == "gcs" and argv[1:] == ["--help"]:
        from gcs.cli import parse_options

        printed = io.StringIO()
        with contextlib.redirect_stdout(printed), pytest.raises(SystemExit) as exited:
            parse_options(["--help"])
        out = printed.getvalue()
        assert exited.value.code == 0, out
        assert "gcs tui" in out.split("\n\n", 1)[0] and "exit status:" in out and "130" in out, out
        return "parsed (--help printed)"
    if prog == "gcs":
        from gcs.cli import parse_options

        args = list(argv[1:])
        if "--config" in args:  # the README's placeholder config: the key it says to set
            i = args.index("--config") + 1
            if not (ROOT / args[i]).exists():
                from gcs.config import default_config_text

                cfg = tmp_path / Path(args[i]).name
                cfg.write_text(default_config_text().replace(
                    "[gcs]\n", f'[gcs]\nsigning_passphrase_env = "{next(iter(env), "X")}"\n', 1))
                args[i] = str(cfg)
            else:
                args[i] = str(ROOT / args[i])
        _placeholder_files(args, tmp_path)
        monkeypatch.chdir(ROOT)
        # As in a terminal (the README's TUI examples): without --headless the TUI and its bus.
        monkeypatch.setattr("gcs.cli._wants_tui", lambda a: not a.headless)
        _cfg, opts, tui = parse_options(args)
        assert tui == opts.operator == ("--headless" not in args)
        assert opts.per_run_dir == ("--log-dir" not in args)
        assert (opts.bus is not None) == (tui or "--bus" in args or "--bus-listen" in args)
        return "parsed (parse_options: flags, config, endpoints, bus)"
    raise AssertionError(f"README command with no rule in tests/test_readme.py: {text!r}")


def test_the_readme_has_the_examples_this_test_expects():
    cmds = [" ".join(c) for c in readme_commands()]
    assert ".venv/bin/gcs --headless --spawn" in cmds
    assert "python -m formation configs/paper.toml --out out/paper" in cmds
    assert "vehicle_sim --sysid 2 --home -35.363262,149.165300,584,0" in cmds  # the inline one
    assert "gcs --headless --spawn --out udp:127.0.0.1:14551" in cmds
    assert len(cmds) >= 20, cmds


@pytest.mark.usefixtures("keep_logging")
def test_every_readme_command_is_accepted_by_its_program(tmp_path, monkeypatch):
    done = {}
    for argv in readme_commands():
        text = " ".join(argv)
        with monkeypatch.context() as m:
            done[text] = _check(list(argv), tmp_path, m)
    assert all(done.values()), done


@pytest.mark.e2e
def test_readme_main_command_runs(tmp_path):
    """`.venv/bin/gcs --headless --spawn`, as the README shows it, with a short flight and this test's
    ports and directory appended (a later flag wins for --speedup/--duration; the log dir is the
    default's rule: a run directory under logs/default with `latest`)."""
    cmd = next(c for c in readme_commands() if " ".join(c) == ".venv/bin/gcs --headless --spawn")
    gcs = Path(sys.executable).parent / "gcs"
    r = subprocess.run([str(gcs), *cmd[1:], "--speedup", "10", "--duration", "3",
                        "--listen", "udpin:127.0.0.1:0"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    metrics = json.loads((tmp_path / "logs" / "default" / "latest" / "metrics.json").read_text())
    assert set(metrics) == {"2", "3"}
    assert r.stdout.count("OK: formation flown") == 1, r.stdout  # once, as the last line
    assert r.stdout.rstrip().splitlines()[-1].startswith("[gcs] OK: formation flown")


@pytest.mark.e2e
def test_readme_offline_command_runs(tmp_path):
    """`python -m formation configs/paper.toml --out out/paper`: run with --out in tmp and 5 s of flight."""
    cmd = next(c for c in readme_commands() if " ".join(c) == "python -m formation configs/paper.toml --out out/paper")
    args = cmd[3:]
    args[args.index("--out") + 1] = str(tmp_path / "paper")
    r = subprocess.run([sys.executable, "-m", "formation", *args, "--duration-s", "5", "--no-plots"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "paper" / "metrics.json").is_file()
