"""The snippets of the README and of ``docs/*.md``, executed: every Python block run as a script (saved to
a file, as a user would), every ``python -m dpp`` command parsed by the real parser (the cheap ones run),
every option of an example or benchmark command found in that script's ``--help`` and every option of a
``python -m dpp study NAME`` command in that study's; and every relative link and anchor of the pages
resolved.  A block is run by its language: ``python`` blocks run, ``bash`` blocks are checked command by
command, a ``text`` block (output, a file tree) is not run.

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
#: The pages whose blocks run: the README and the docs.
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
TEXTS = {p.relative_to(ROOT).as_posix(): p.read_text(encoding="utf-8") for p in PAGES}
README = TEXTS["README.md"]


def _blocks(lang: str) -> list[str]:
    """The ``lang`` blocks of every page, in page order."""
    return [b for text in TEXTS.values() for b in re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)]


def _block_ids(lang: str) -> list[str]:
    return [f"{page}:{i}" for page, text in TEXTS.items()
            for i, _ in enumerate(re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S))]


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


def test_the_pages_have_the_snippets_this_test_runs():
    assert len(_blocks("python")) >= 3 and len(_commands()) >= 25
    assert re.findall(r"```python\n", README) and len(README.splitlines()) <= 200  # a README a newcomer reads


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(_blocks("python"))), ids=_block_ids("python"))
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
    assert cp.returncode == 0, f"Python block {_block_ids('python')[index]} failed:\n{code}\n{cp.stdout[-2000:]}\n{cp.stderr[-4000:]}"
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
        if argv[-1:] == ["--help"] or argv[:1] == ["--version"]:  # help and version print and exit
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
    (tmp_path / "out").mkdir()  # docs/cli.md's 'mkdir -p out'
    ran = 0
    for argv in dict.fromkeys(tuple(a) for a in _dpp_commands()):  # a command on two pages runs once
        if argv and argv[0] in _CHEAP_COMMANDS:
            assert main(list(argv)) == 0, argv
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
        assert (ROOT / script).is_file(), f"the docs name {script}, which does not exist"
        if script not in helps:
            helps[script] = _help(script)
            if script.endswith("compare.py") and "rdpp_compare" not in script:  # passes its other options on
                helps[script] += _help("examples/rdpp_compare.py")
        for opt in (w.split("=")[0] for w in words[2:] if w.startswith("--")):
            assert re.search(rf"{re.escape(opt)}\b", helps[script]), f"{script} has no option {opt} (docs: {c})"
            checked += 1
    assert checked >= 10


def test_every_option_of_a_study_command_exists(capsys):
    """``python -m dpp study NAME --opt ...``: the parser takes any options after NAME, so each is looked up
    in the study's own ``--help``."""
    from dpp.cli import main

    helps: dict[str, str] = {}
    checked = 0
    for argv in _dpp_commands():
        if len(argv) < 2 or argv[0] != "study" or argv[1].startswith("-"):
            continue
        name = argv[1]
        if name not in helps:
            with pytest.raises(SystemExit):
                main(["study", name, "--help"])
            helps[name] = capsys.readouterr().out
        for opt in (w.split("=")[0] for w in argv[2:] if w.startswith("--")):
            assert re.search(rf"{re.escape(opt)}\b", helps[name]), f"study {name} has no option {opt}"
            checked += 1
    assert checked >= 8


#: A Markdown link ``[text](target)`` (images too), the target up to a space or ``)``.
_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _anchors(text: str) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation dropped, spaces as hyphens."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    out = set()
    for h in re.findall(r"^#{1,6} +(.+?) *$", text, flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-")
        out.add(slug)
    return out


def _link_pages() -> list[Path]:
    """The pages whose links are checked: the README, the docs and every Markdown file under results/."""
    return [*PAGES, *sorted((ROOT / "results").rglob("*.md"))]


def test_the_anchor_rule_is_githubs():
    assert _anchors("# Reference results (this version, CPU)\n## `experiment`: every run of a suite\n") == {
        "reference-results-this-version-cpu", "experiment-every-run-of-a-suite"}


@pytest.mark.parametrize("page", _link_pages(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_and_anchor_resolves(page):
    text = page.read_text(encoding="utf-8")
    bad = []
    for target in _LINK.findall(re.sub(r"```.*?```", "", text, flags=re.S)):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest.read_text(encoding="utf-8")):
            bad.append(f"{target} (no heading #{anchor})")
        elif not dest.is_relative_to(ROOT):
            bad.append(f"{target} (outside the repository)")
    assert bad == [], f"{page.relative_to(ROOT)}: broken links {bad}"


def test_the_architecture_page_holds_the_layer_map():
    """``docs/architecture.md`` lists every entry of tests/test_layering.py's MODULE_MAP with its layer."""
    from test_layering import MODULE_MAP

    text = TEXTS["docs/architecture.md"]
    rows = {m: int(layer) for layer, m in re.findall(r"^\| (\d) \| `([\w.]+)` \|", text, flags=re.M)}
    want = {m: layer for m, (layer, _) in MODULE_MAP.items()}
    add = [f"| {want[m]} | `{m}` | {MODULE_MAP[m][1]} |" for m in sorted(want) if rows.get(m) != want[m]]
    drop = sorted(m for m in rows if rows[m] != want.get(m))
    assert not add and not drop, f"docs/architecture.md: add (or correct) the rows {add}; drop the rows of {drop}"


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
