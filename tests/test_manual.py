"""The manual: ``mkdocs build --strict`` succeeds, the README stays short, every relative link
points to a file, and the docstrings' roles are checked cross-references."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
ROLES_EXTENSION = DOCS / "hooks" / "griffe_roles.py"
CONFIG_TABLES = DOCS / "hooks" / "config_table.py"
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)
INLINE_CODE = re.compile(r"(`+).+?\1", re.DOTALL)


def mkdocs_build(config: Path, site: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "-d", str(site)],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=240,
    )  # fmt: skip


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The manual built once, strictly, from another directory than the repository's."""
    out = tmp_path_factory.mktemp("manual")
    result = mkdocs_build(ROOT / "mkdocs.yml", out / "site", cwd=out)
    assert result.returncode == 0, f"mkdocs build --strict failed:\n{result.stdout}\n{result.stderr}"
    return out / "site"


def test_the_manual_builds_strictly_with_every_page(site):
    for page in ["index.html", "getting-started/index.html", "benchmark/index.html", "changelog/index.html"]:
        assert (site / page).is_file(), page
    api = sorted((site / "api").glob("*/index.html"))
    assert len(api) >= 8, api


def test_files_outside_docs_are_in_the_site(site):
    """The results' figures and pages the manual shows (the hook's work) are in the built site."""
    for path in [
        "results/paper/gap.png",
        "results/speed/decision_time_vs_vehicles.png",
        "results/benchmark/report.html",
        "results/benchmark/summary/index.html",
        "examples/cut_in_gap.json",
        "report.png",
    ]:
        assert (site / path).is_file(), path


def test_every_image_of_the_built_pages_is_there(site):
    pages = [p for p in site.rglob("index.html") if "api" not in p.relative_to(site).parts]
    images = [
        (page, src) for page in pages for src in re.findall(r'<img[^>]* src="([^":]+)"', page.read_text())
    ]
    assert len(images) >= 13, len(images)  # the figures the README showed
    missing = [(str(p.relative_to(site)), s) for p, s in images if not (p.parent / s).is_file()]
    assert not missing, missing


def test_docstring_roles_are_links_in_the_api_pages(site):
    html = "".join(page.read_text() for page in (site / "api").glob("*/index.html"))
    assert not re.search(r":(func|class|mod|meth|data|attr):`", html), "a role was left as text"
    assert not re.search(r"\]\[(hmdp_gym|agents)\.", html), "a link was left as Markdown"
    links = re.findall(r'class="autorefs autorefs-internal"(?: title="[^"]*")? href="[^"]*#([\w.]+)"', html)
    assert len(links) >= 100, len(links)
    assert "hmdp_gym.lateral.quintic" in links


def test_readme_is_at_most_200_lines():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines; the rest belongs in docs/"


def relative_links(markdown: str) -> list[str]:
    """The relative link and image targets of a Markdown text, code left out, anchors dropped."""
    text = INLINE_CODE.sub("", FENCE.sub("", markdown))
    targets = [match[1] for match in LINK.finditer(text)]
    return [t.split("#")[0] for t in targets if not re.match(r"^[a-z]+:|^#", t)]


def test_link_finder_sees_links_and_skips_code():
    text = "[a](x.md#y) ![b](img/p.png) [c](https://e.org) [d](#z) `[e](no.md)`\n```\n[f](no2.md)\n```\n"
    assert relative_links(text) == ["x.md", "img/p.png"]


@pytest.mark.parametrize(
    "page", [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted(DOCS.rglob("*.md"))], ids=lambda p: p.name
)
def test_every_relative_link_points_to_a_file(page):
    missing = [t for t in relative_links(page.read_text()) if not (page.parent / t).exists()]
    assert not missing, f"{page.relative_to(ROOT)} links to missing files: {missing}"


def test_readme_test_command_is_what_ci_runs():
    """The README's test command installs the same extras as `.ci/run`, so it builds the manual too."""
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    command = re.search(r'pip install -e "\.\[([\w,]+)\]" && python -m pytest', readme)
    install = re.search(r'pip install --quiet -e "\.\[([\w,]+)\]"', ci)
    assert command and install
    assert command[1] == install[1]
    assert "python -m pytest" in ci


def test_the_config_tables_are_the_declaration():
    """docs/environment.md holds the tables hmdp_gym/settings.py makes: one row per setting, none stale."""
    spec = importlib.util.spec_from_file_location("config_table_under_test", CONFIG_TABLES)
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    page = (DOCS / "environment.md").read_text()
    assert tables.rewrite(page) == page, "run python docs/hooks/config_table.py"
    regions = {name: body for _, name, body, _ in tables.REGION.findall(page)}
    assert set(regions) == set(tables.TABLES)
    for name, settings in tables.TABLES.items():
        keys = re.findall(r"^\| `(\w+)` \|", regions[name], re.MULTILINE)
        assert keys == [setting.name for setting in settings], name


# ---------------------------------------------------------------------------- the roles extension
def load_roles_extension():
    spec = importlib.util.spec_from_file_location("griffe_roles_under_test", ROLES_EXTENSION)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_role_forms():
    roles = load_roles_extension()
    assert roles.split_target("~a.b.c") == ("a.b.c", "c", True)
    assert roles.split_target("!a.b") == ("a.b", "a.b", False)
    assert roles.split_target("the step <a.B.step>") == ("a.B.step", "the step", True)
    assert roles.is_public("a.B.__init__") and not roles.is_public("a._b.c")
    text = ":param a, b: shape ``(n,)``\n    [m]\n:returns: x"
    assert (
        roles.split_params(text)
        == ":param a: shape ``(n,)``\n    [m]\n:param b: shape ``(n,)``\n    [m]\n:returns: x"
    )
    after = "Intro.\n\n:param a: x\n    more\n\nA paragraph\nafter the fields."
    assert roles.lift_paragraphs(after) == "Intro.\n\nA paragraph\nafter the fields.\n\n:param a: x\n    more"


DEMO = '''"""Demo: :func:`present`, :class:`~demo.Thing`, :meth:`Thing.go`, :func:`_hidden`, {extra}."""


def present():
    """Here; over [t0, t1] [m]."""


def _hidden():
    """Private."""


class Thing:
    """A thing."""

    def go(self):
        """Go: :meth:`go` again."""
'''


def demo_project(root: Path, extra: str) -> Path:
    (root / "src").mkdir()
    (root / "src" / "demo.py").write_text(DEMO.format(extra=extra))
    (root / "docs").mkdir()
    (root / "docs" / "index.md").write_text("# Demo\n\n::: demo\n")
    (root / "mkdocs.yml").write_text(
        "site_name: demo\nplugins:\n  - mkdocstrings:\n      handlers:\n        python:\n"
        "          paths: [src]\n          options:\n            docstring_style: sphinx\n"
        "            scoped_crossrefs: true\n            show_root_heading: true\n"
        f"            extensions:\n              - {ROLES_EXTENSION}\n"
    )
    return root / "mkdocs.yml"


def test_a_role_that_names_nothing_fails_the_strict_build(tmp_path):
    config = demo_project(tmp_path, ":func:`absent`")
    result = mkdocs_build(config, tmp_path / "site", cwd=tmp_path)
    assert result.returncode != 0
    assert "demo.py:1: demo: :func:`absent` names nothing that exists" in result.stderr + result.stdout


def test_roles_resolve_from_where_the_docstring_stands(tmp_path):
    config = demo_project(tmp_path, ":mod:`demo`")
    result = mkdocs_build(config, tmp_path / "site", cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    html = (tmp_path / "site" / "index.html").read_text()
    for target in ["demo.present", "demo.Thing", "demo.Thing.go", "demo"]:
        assert f'href="#{target}"' in html, target
    assert "<code>_hidden</code>" in html  # private: shown, not linked
    assert "[t0, t1] [m]" in html  # a unit after an interval is no reference link
