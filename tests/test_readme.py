"""The README's snippets, executed: every Python block run as a script (saved to a file, as a user
would), every ``python -m dpp`` command parsed by the real parser (the cheap ones run), and every
option of an example or benchmark command found in that script's ``--help``.

The expensive Python block (a Dask experiment of 400 episodes × 4 seeds against the full observer)
runs with documented substitutions that shrink its work and nothing else (:data:`CHEAP`: 50 episodes,
the window it prints, 1 seed, the small ``lstm-quick`` observer, 2 Dask workers); the ``n`` its comment
states must be its own grid's (problems × seeds), and the printed ``n`` the shrunk grid's.
"""

from __future__ import annotations

import ast
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def _commands() -> list[str]:
    """The shell commands of the bash blocks, continuation lines joined, comments dropped."""
    out = []
    for block in _blocks("bash"):
        text = block.replace("\\\n", " ")
        for line in text.splitlines():
            line = line.split("  #")[0].split(" # ")[0].strip()
            if line and not line.startswith("#"):
                out.append(line)
    return out


#: Substitutions that make a Python block cheap; each must occur in the block it is for.
CHEAP = {"episodes=400": "episodes=50", "seeds=4": "seeds=1", 'observer="lstm"': 'observer="lstm-quick"',
         "n_workers=4": "n_workers=2"}


def _grid_runs(code: str) -> int:
    """Problems × seeds of the block's ``run_experiment`` call."""
    problems = ast.literal_eval(re.search(r"problems=(\[[^\]]*\])", code).group(1))
    return len(problems) * int(re.search(r"seeds=(\d+)", code).group(1))


def test_the_readme_has_the_snippets_this_test_runs():
    assert len(_blocks("python")) >= 2 and len(_commands()) >= 25


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(_blocks("python"))))
def test_python_block_runs_as_a_script(index, tmp_path):
    code = _blocks("python")[index]
    expected_n = None
    if "LocalCluster" in code:
        assert int(re.search(r"'n': (\d+)", code).group(1)) == _grid_runs(code)  # the comment tells the truth
        for a, b in CHEAP.items():
            assert code.count(a) == 1, f"the Dask block no longer has {a!r} once; update CHEAP"
            code = code.replace(a, b)
        expected_n = _grid_runs(code)
    script = tmp_path / f"readme_block_{index}.py"
    script.write_text(code)
    cp = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert cp.returncode == 0, f"README Python block {index} failed:\n{code}\n{cp.stdout[-2000:]}\n{cp.stderr[-4000:]}"
    if expected_n is not None:
        printed = ast.literal_eval(cp.stdout.strip().splitlines()[-1])
        assert printed["n"] == expected_n and 0.0 <= printed["ci_lo"] <= printed["mean"] <= printed["ci_hi"] <= 1.0
        assert (tmp_path / "out").is_dir() and not (tmp_path / "exp49").exists()  # examples write under out/


def _dpp_commands() -> list[list[str]]:
    return [shlex.split(c)[3:] for c in _commands() if c.startswith("python -m dpp")]


def test_every_dpp_command_of_the_readme_parses():
    from dpp.cli import build_parser

    cmds = _dpp_commands()
    assert len(cmds) >= 15
    parser = build_parser()
    for argv in cmds:
        if argv == ["--help"]:
            continue
        try:
            args = parser.parse_args(argv)
        except SystemExit:
            pytest.fail(f"README command does not parse: python -m dpp {' '.join(argv)}")
        assert getattr(args, "func", None), argv


#: README commands cheap enough to run here (the others are parsed above: they train or run for minutes).
_CHEAP_COMMANDS = ("maps", "plan")


def test_the_cheap_dpp_commands_of_the_readme_run(tmp_path, monkeypatch, capsys):
    from dpp.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()  # the README's 'mkdir -p out'
    ran = 0
    for argv in _dpp_commands():
        if argv and argv[0] in _CHEAP_COMMANDS:
            assert main(argv) == 0, argv
            ran += 1
    assert ran >= 5
    assert (tmp_path / "out" / "ds4.png").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing written outside out/


def _help(script: str) -> str:
    cp = subprocess.run([sys.executable, script, "--help"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert cp.returncode == 0, cp.stderr
    return cp.stdout


@pytest.mark.slow
def test_every_option_of_an_example_or_benchmark_command_exists():
    helps: dict[str, str] = {}
    checked = 0
    for c in _commands():
        words = shlex.split(c)
        if len(words) < 2 or words[0] != "python" or not words[1].endswith(".py"):
            continue
        script = words[1]
        assert (ROOT / script).is_file(), f"README names {script}, which does not exist"
        if script not in helps:
            helps[script] = _help(script)
            if script.endswith("compare.py") and "rdpp_compare" not in script:  # passes its other options on
                helps[script] += _help("examples/rdpp_compare.py")
        for opt in (w.split("=")[0] for w in words[2:] if w.startswith("--")):
            assert re.search(rf"{re.escape(opt)}\b", helps[script]), f"{script} has no option {opt} (README: {c})"
            checked += 1
    assert checked >= 10


def test_benchmark_commands_of_the_benchmarks_readme_exist():
    text = (ROOT / "benchmarks" / "README.md").read_text()
    for line in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for c in line.splitlines():
            words = shlex.split(c.split("#")[0].replace("\\", ""))
            if len(words) >= 2 and words[0] == "python":
                assert (ROOT / words[1]).is_file(), c


def test_the_readme_commands_write_under_out_or_to_a_named_shared_folder():
    """'Examples write under out/': no command of the README writes into the current folder."""
    for c in _commands():
        words = shlex.split(c)
        for flag in ("--out", "--plot", "--out-dir"):
            if flag in words:
                target = words[words.index(flag) + 1]
                assert target.startswith(("out/", "/")), c
    for block in _blocks("python"):
        for target in re.findall(r'out_dir="([^"]+)"', block):
            assert target.startswith("out/"), block


def test_each_cache_default_is_stated_in_the_other_commands_help():
    from dpp.cli import build_parser

    helps = {}
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name in ("rdpp", "experiment"):
        helps[name] = sub.choices[name].format_help()
    assert "OUT/observers" in helps["rdpp"] and "~/.cache/dpp" in helps["experiment"]
