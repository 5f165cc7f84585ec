"""MkDocs hooks: pages that are generated from the code at build time, so they never drift.

A page asks for generated text with an HTML comment on a line of its own:

- ``<!-- marl-attn: scenario-reference -->``: every scenario field, one table per section
  (:func:`schema_tables.markdown`, from the pydantic models);
- ``<!-- marl-attn: cli-reference -->``: every ``marl-attn`` subcommand's ``--help``
  (from :func:`marl_attn.cli.main._parser`).

A marker that cannot be filled fails the build. Repository files that a page shows as they
are (a bundled scenario, the changelog) are included by ``pymdownx.snippets`` instead.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import sys
from contextlib import contextmanager
from pathlib import Path

from mkdocs.exceptions import PluginError

ROOT = Path(__file__).resolve().parents[1]

MARKER = re.compile(r"^<!--\s*marl-attn:\s*(?P<body>.+?)\s*-->[ \t]*$", re.M)
HELP_COLUMNS = "92"


def on_page_markdown(markdown: str, page, config, files, **kwargs) -> str:
    def fill(m: re.Match) -> str:
        try:
            what, *args = shlex.split(m.group("body"))
            return render(what, args)
        except (KeyError, ValueError, OSError) as err:
            raise PluginError(f"{page.file.src_path}: {m.group(0)}: {err}") from err

    return MARKER.sub(fill, markdown)


def render(what: str, args: list[str]) -> str:
    for where in (ROOT, ROOT / "docs" / "_scripts"):  # MkDocs restores sys.path after loading
        if str(where) not in sys.path:
            sys.path.insert(0, str(where))
    if what == "scenario-reference":
        from schema_tables import markdown

        return markdown(heading_level=2)
    if what == "cli-reference":
        return cli_reference()
    raise KeyError(f"unknown marker {what!r}")


@contextmanager
def _help_env():
    """A fixed help width and no colours, whatever the terminal of the build."""
    saved = {k: os.environ.get(k) for k in ("COLUMNS", "NO_COLOR")}
    os.environ["COLUMNS"], os.environ["NO_COLOR"] = HELP_COLUMNS, "1"
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def cli_reference() -> str:
    """A table of the subcommands, then each one's ``--help``."""
    from marl_attn.cli.main import _parser

    with _help_env():
        ap = _parser()
        sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
        helps = {c.dest: c.help or "" for c in sub._choices_actions}
        lines = [
            "| command | what it does |",
            "| --- | --- |",
            *(f"| [`marl-attn {n}`](#cli-{n}) | {helps.get(n, '')} |" for n in sub.choices),
            "",
            "## `marl-attn` {#cli-main}",
            "",
            "```text",
            ap.format_help().rstrip(),
            "```",
            "",
        ]
        for name, parser in sub.choices.items():
            lines += [
                f"## `marl-attn {name}` {{#cli-{name}}}",
                "",
                "```text",
                parser.format_help().rstrip(),
                "```",
                "",
            ]
    return "\n".join(lines)
