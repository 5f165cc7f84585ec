"""The docs run: every tutorial's code blocks in order, every YAML snippet, the site's build.

The pages that run are the ``docs/tutorials/*.md`` files, ``docs/guide.md`` and ``README.md``.
Their fenced blocks run in order, each page in a fresh temporary working directory and a
process of its own (pages run side by side, ``MARL_ATTN_DOCS_JOBS`` at a time, default: the
number of CPUs, at least 2):

- ```` ```python ````: executed in one namespace shared by the page's Python blocks;
- ```` ```bash ```` (or ``sh``, ``shell``): a script run by ``bash -e`` in the same
  directory, with this interpreter's ``bin`` directory first on ``PATH`` (and a
  ``marl-attn`` there if the package is not installed), ``PYTHONPATH`` the repository and
  ``MPLBACKEND=Agg``;
- ```` ```yaml title="NAME" ````: written to the file NAME before the next blocks run;
- any block with ``skip-test`` after its language (```` ```bash skip-test ````) is not run,
  only checked to be valid Python (``compile``) or bash (``bash -n``); it is for the
  commands of the full schedules, which take minutes;
- other blocks (``text``, ``mermaid`` ...) are shown, not run.

A line ``--8<-- "PATH"`` inside a block (``pymdownx.snippets``) stands for the repository
file PATH, as on the built site. A failure names the page, the block's number and its line.
Besides the pages that run: every Python and bash block of any page must parse, every
```` ```yaml ```` block must be a valid scenario (loaded from a file: a whole one, with
``track``, as written; a fragment laid over the ``paper`` scenario), every example of the
scenario reference must load, and ``mkdocs build --strict`` must pass (skipped when mkdocs is
not installed, unless the environment variable ``CI`` is set).

Run one page by hand: ``python tests/docs/test_docs.py docs/tutorials/quickstart.md [DIR]``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
TUTORIALS = sorted((DOCS / "tutorials").glob("*.md"))
RUNS = [*TUTORIALS, DOCS / "guide.md", ROOT / "README.md"]  # the pages whose blocks run
PAGE_TIMEOUT = 900  # [s] a tutorial page at most
SKIP = "skip-test"
BASH = ("bash", "sh", "shell")

FENCE = re.compile(
    r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})(?P<info>[^\n`]*)\n"
    r"(?P<body>.*?)^(?P=indent)(?P=fence)[ \t]*$",
    re.M | re.S,
)
SNIPPET = re.compile(r'^[ \t]*--8<--[ \t]+"(?P<path>[^"]+)"[ \t]*$', re.M)


@dataclass
class Block:
    page: str  # relative to the repository
    number: int  # 1-based, among the page's fenced blocks
    line: int  # of the opening fence
    lang: str
    words: tuple[str, ...]
    title: str | None
    code: str

    @property
    def where(self) -> str:
        return f"{self.page}: block {self.number} ({self.lang or 'no language'}, line {self.line})"

    @property
    def skipped(self) -> bool:
        return SKIP in self.words


def blocks(path: Path) -> list[Block]:
    """The fenced code blocks of a Markdown page, in order."""
    text = path.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        info = m.group("info").strip().strip("{}").strip()
        title = re.search(r'title="([^"]*)"', info)
        words = tuple(w.lstrip(".") for w in re.sub(r'\w+="[^"]*"', " ", info).split())
        indent = len(m.group("indent"))
        body = "".join(line[indent:] for line in m.group("body").splitlines(keepends=True))
        body = SNIPPET.sub(lambda s: (ROOT / s.group("path")).read_text().rstrip("\n"), body)
        out.append(
            Block(
                page=str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
                number=len(out) + 1,
                line=text.count("\n", 0, m.start()) + 1,
                lang=words[0].lower() if words else "",
                words=words[1:],
                title=title.group(1) if title else None,
                code=body,
            )
        )
    return out


def all_pages() -> list[Path]:
    return [*sorted(DOCS.rglob("*.md")), ROOT / "README.md"]


# -- running a page --------------------------------------------------------------------------
def tool_env(scratch: Path) -> dict:
    """The environment of bash blocks: this interpreter's bin first on PATH, the repository
    importable, no display needed."""
    env = dict(os.environ)
    bins = [str(Path(sys.executable).parent)]
    if not (Path(sys.executable).parent / "marl-attn").exists():  # not installed: a stand-in
        shim = scratch / "bin" / "marl-attn"
        shim.parent.mkdir(parents=True, exist_ok=True)
        shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m marl_attn.cli "$@"\n')
        shim.chmod(0o755)
        bins.append(str(shim.parent))
    env["PATH"] = os.pathsep.join([*bins, env.get("PATH", "")])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    env["MPLBACKEND"] = "Agg"
    return env


def run_page(page: Path, workdir: Path) -> dict:
    """Run a page's blocks in ``workdir``; {"ok": True} or what failed, where, and why."""
    workdir.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix="docs-page-"))
    try:
        return _run_blocks(page, workdir, scratch)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _run_blocks(page: Path, workdir: Path, scratch: Path) -> dict:
    env = tool_env(scratch)
    os.chdir(workdir)
    os.environ["MPLBACKEND"] = "Agg"
    sys.path.insert(0, str(ROOT))
    namespace: dict = {"__name__": "__main__"}
    done = []
    for b in blocks(page):
        t0 = time.perf_counter()
        if b.lang == "python" or b.lang in BASH:
            print(f"--- {b.where}{' (skip-test: parsed only)' if b.skipped else ''}", flush=True)
        try:
            if b.lang == "python":
                # Padded so that a traceback names the page's own line numbers.
                code = compile("\n" * b.line + b.code, str(page), "exec")
                if not b.skipped:
                    exec(code, namespace)
            elif b.lang in BASH:
                script = scratch / f"block{b.number}.sh"
                script.write_text(b.code)
                args = ["bash", "-n" if b.skipped else "-e", str(script)]
                proc = subprocess.run(args, cwd=workdir, env=env, timeout=PAGE_TIMEOUT)
                if proc.returncode != 0:
                    why = f"bash -e exited with {proc.returncode} (its output is below)"
                    return {"ok": False, "where": b.where, "error": why}
            elif b.lang == "yaml" and b.title and not b.skipped:
                (workdir / b.title).write_text(b.code)
        except Exception:
            tb = traceback.format_exc(limit=-8)
            return {"ok": False, "where": b.where, "error": tb, "done": done}
        sys.stdout.flush()
        done.append((b.number, round(time.perf_counter() - t0, 1)))
    return {"ok": True, "done": done}


@dataclass
class PageRun:
    returncode: int
    result: dict | None
    log: str
    seconds: float


def _run_page_process(page: Path, workdir: Path) -> PageRun:
    result_file = workdir.parent / (workdir.name + ".json")
    log_file = workdir.parent / (workdir.name + ".log")
    env = tool_env(workdir.parent)
    t0 = time.perf_counter()
    with open(log_file, "w") as log:
        cmd = [sys.executable, str(Path(__file__).resolve()), str(page), str(workdir)]
        try:
            proc = subprocess.run(
                [*cmd, str(result_file)], stdout=log, stderr=subprocess.STDOUT, env=env,
                timeout=PAGE_TIMEOUT, cwd=workdir.parent,
            )  # fmt: skip
            code = proc.returncode
        except subprocess.TimeoutExpired:
            code = -1
    result = json.loads(result_file.read_text()) if result_file.exists() else None
    return PageRun(code, result, log_file.read_text(errors="replace"), time.perf_counter() - t0)


def _page_id(page: Path) -> str:
    return str(page.relative_to(ROOT))


def _runs_code(page: Path) -> bool:
    return any(b.lang in ("python", *BASH) and not b.skipped for b in blocks(page))


def _cost(page: Path) -> tuple[int, int]:
    """Longest first: the training runs (``train``, ``Runner(``), then the lines that run."""
    code = "".join(b.code for b in blocks(page) if not b.skipped)
    return -len(re.findall(r"\btrain\b|\bRunner\(", code)), -code.count("\n")


@pytest.fixture(scope="module")
def page_runs(request, tmp_path_factory):
    """{page id: a future PageRun}, started together for the tutorial tests selected."""
    wanted = {
        item.callspec.params["page"]
        for item in request.session.items
        if getattr(item, "originalname", None) == "test_tutorial_runs" and hasattr(item, "callspec")
    }
    jobs = int(os.environ.get("MARL_ATTN_DOCS_JOBS", max(2, os.cpu_count() or 1)))
    base = tmp_path_factory.mktemp("tutorials")
    pool = ThreadPoolExecutor(max_workers=max(1, jobs))
    futures = {}
    for page in sorted(RUNS, key=_cost):
        pid = _page_id(page)
        if pid in wanted and _runs_code(page):
            workdir = base / pid.replace("/", "-").removesuffix(".md")
            futures[pid] = pool.submit(_run_page_process, page, workdir)
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


@pytest.mark.parametrize("page", [_page_id(p) for p in RUNS])
def test_tutorial_runs(page, page_runs):
    if page not in page_runs:
        return  # a page without code to run (the tutorials' index)
    run = page_runs[page].result()
    if run.result and run.result.get("ok"):
        return
    if run.result:
        why = f"{run.result['where']} failed:\n{run.result['error']}"
    else:
        why = (
            f"{page}: the page's process ended with code {run.returncode} after "
            f"{run.seconds:.0f} s (-1: timed out after {PAGE_TIMEOUT} s)"
        )
    pytest.fail(f"{why}\n--- output (last 4000 characters) ---\n{run.log[-4000:]}", False)


def test_there_are_tutorials_with_code():
    names = {p.stem for p in TUTORIALS}
    assert {"quickstart", "scenario", "own-agent", "reproduce", "sb3"} <= names, names
    for page in TUTORIALS:
        if page.stem != "index":
            assert _runs_code(page), f"{page}: no block runs"


# -- every page ------------------------------------------------------------------------------
def test_every_python_and_bash_block_parses(tmp_path):
    bad = []
    for page in all_pages():
        for b in blocks(page):
            if b.lang == "python":
                try:
                    compile(b.code, b.where, "exec")
                except SyntaxError as err:
                    bad.append(f"{b.where}: {err}")
            elif b.lang in BASH:
                script = tmp_path / "block.sh"
                script.write_text(b.code)
                proc = subprocess.run(["bash", "-n", str(script)], capture_output=True, text=True)
                if proc.returncode:
                    bad.append(f"{b.where}: {proc.stderr.strip()}")
    assert not bad, "\n".join(bad)


def _yaml_blocks() -> list[Block]:
    return [b for p in all_pages() for b in blocks(p) if b.lang == "yaml" and not b.skipped]


def _merged(base: dict, over: dict) -> dict:
    """``over`` laid over ``base``: sections merge, any other value replaces."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


@pytest.mark.parametrize("block", _yaml_blocks(), ids=lambda b: f"{b.page}:{b.line}")
def test_yaml_snippet_is_a_valid_scenario(block, tmp_path):
    from marl_attn.scenario import ScenarioError, bundled_dir, load_scenario

    data = yaml.safe_load(block.code)
    assert isinstance(data, dict), f"{block.where}: not a mapping"
    path = tmp_path / Path(block.title or "snippet.yaml").name
    if "track" in data:  # a whole scenario, as written
        path.write_text(block.code)
    else:  # a fragment: laid over the paper's scenario
        paper = yaml.safe_load((bundled_dir() / "paper.yaml").read_text())
        path.write_text(yaml.safe_dump(_merged(paper, data), sort_keys=False))
    try:
        load_scenario(path)
    except ScenarioError as err:
        pytest.fail(f"{block.where} is not a valid scenario:\n{err}", False)


def test_scenario_reference_covers_every_field_with_a_valid_example():
    from pydantic import BaseModel

    from marl_attn.scenario import Scenario, ScenarioError, load_scenario

    sys.path.insert(0, str(ROOT / "docs" / "_scripts"))
    from schema_tables import REQUIRED, markdown, sections

    secs = sections()
    paths = {f.path for s in secs for f in s.fields}

    def walk(model: type[BaseModel], prefix: str):
        for name, info in model.model_fields.items():
            yield prefix + name
            ann = info.annotation
            sub = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
            args = getattr(ann, "__args__", ())
            if sub is None and args and isinstance(args[0], type):
                sub = args[0] if issubclass(args[0], BaseModel) else None
                if sub is not None:
                    yield from walk(sub, f"{prefix}{name}[].")
                    continue
            if sub is not None:
                yield from walk(sub, f"{prefix}{name}.")

    missing = set(walk(Scenario, "")) - paths
    assert not missing, f"fields missing from the reference: {sorted(missing)}"
    page = markdown()
    leaves = [f for s in secs for f in s.fields if f.section is None]
    for f in leaves:
        assert f"`{f.name}`" in page, f.path
        assert f.default is REQUIRED or f.example is not None, f"{f.path}: no example"

    # One load per section and scenario; a failing group is retried field by field.
    groups: dict[tuple[str, str], list] = {}
    for f in leaves:
        if f.example is not None:
            groups.setdefault((f.example_source, f.path.rsplit(".", 1)[0]), []).append(f)
    bad = []
    for (source, _), fs in groups.items():
        try:
            load_scenario(source, **{f.override_path: f.example for f in fs})
            continue
        except ScenarioError:
            pass
        for f in fs:
            try:
                load_scenario(source, **{f.override_path: f.example})
            except ScenarioError as err:
                bad.append(f"{f.path} = {f.example!r} in {source}: {err}")
    assert not bad, "examples of the scenario reference that do not load:\n" + "\n".join(bad)


# -- the site --------------------------------------------------------------------------------
def test_mkdocs_build_strict(tmp_path):
    needed = ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python")
    missing = [m for m in needed if _find_spec(m) is None]
    if missing:
        msg = f"not installed: {', '.join(missing)} (pip install '.[docs]')"
        if os.environ.get("CI"):
            pytest.fail(msg, False)
        pytest.skip(msg)
    site = tmp_path / "site"
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site),
         "--config-file", str(ROOT / "mkdocs.yml")],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
        env={**tool_env(tmp_path), "NO_MKDOCS_2_WARNING": "1"},
    )  # fmt: skip
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    env_page = (site / "reference" / "env" / "index.html").read_text()
    for text in ("Observation Space", "Action Space", "lde_mn", "full_observer", "Discrete(12)"):
        assert text in env_page, f"the env page lacks {text!r}"
    scenario_page = (site / "reference" / "scenario" / "index.html").read_text()
    for text in ("control_points", "lane_width", "perception.costs", "max_motor_steps"):
        assert text in scenario_page, f"the scenario reference lacks {text!r}"
    cli_page = (site / "reference" / "cli" / "index.html").read_text()
    for text in ("marl-attn train", "--quick", "marl-attn validate", "marl-attn snapshot"):
        assert text in cli_page, f"the command-line page lacks {text!r}"
    assert not (site / "hooks.py").exists(), "docs/hooks.py must not be published"


def _find_spec(name: str):
    try:
        return importlib.util.find_spec(name)
    except ModuleNotFoundError:
        return None


if __name__ == "__main__":  # one page, by hand or from test_tutorial_runs
    page_arg = Path(sys.argv[1]).resolve()
    work = Path(sys.argv[2]).resolve() if len(sys.argv) > 2 else Path(tempfile.mkdtemp())
    outcome = run_page(page_arg, work)
    if len(sys.argv) > 3:
        Path(sys.argv[3]).write_text(json.dumps(outcome))
    if not outcome["ok"]:
        print(f"FAILED {outcome['where']}:\n{outcome['error']}", file=sys.stderr)
    else:
        print(f"ok: {page_arg} in {work} (block, seconds: {outcome['done']})")
    sys.exit(0 if outcome["ok"] else 1)
