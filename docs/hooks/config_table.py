"""MkDocs hook: the manual's config tables, made from the declaration (``hmdp_gym/settings.py``).

``docs/environment.md`` holds each table between ``<!-- config-table NAME -->`` and
``<!-- /config-table -->``, NAME one of :data:`TABLES`. When the manual is built, this hook writes
the tables the declaration makes into the page, and warns (so ``mkdocs build --strict`` fails)
where the file holds another table; ``python docs/hooks/config_table.py`` rewrites the file.
``tests/test_manual.py`` checks that the file holds the tables as the declaration makes them.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any

from hmdp_gym.settings import ENV_SETTINGS, MPC_SETTINGS, VIEWER_SETTINGS
from hmdp_gym.validation import Setting

TABLES = {"env": ENV_SETTINGS, "frame": VIEWER_SETTINGS, "mpc": MPC_SETTINGS}
"""The tables by name; a ``dict`` setting named like a table links to it."""
PAGE = Path(__file__).resolve().parents[1] / "environment.md"
REGION = re.compile(r"(<!-- config-table (\w+) -->\n)(.*?)(<!-- /config-table -->)", re.DOTALL)
HEADER = "| key | default | values | unit | meaning |\n|---|---|---|---|---|\n"
logger = logging.getLogger("mkdocs.hooks.config_table")


def show(value: Any) -> str:
    """A default as the table writes it: ``"mpc"``, ``None``, ``True``, ``3.8``, ``c0 1, c1 0``."""
    if isinstance(value, str):
        return f'`"{value}"`'
    if value is None or isinstance(value, bool):
        return f"`{value}`"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, dict):
        return ", ".join(f"{key} {show(item)}" for key, item in value.items())
    if isinstance(value, list):
        return "[" + ", ".join(show(item) for item in value) + "]"
    return str(value)


def accepted(setting: Setting) -> str:
    """What a setting accepts: its type and range, its choices, or its own description."""
    if setting.type is float:
        bounds = [
            f"{sign} {bound:g}"
            for sign, bound in (
                (">", setting.above),
                (">=", setting.at_least),
                ("<", setting.below),
                ("<=", setting.at_most),
            )
            if bound is not None
        ]
        text = "number " + " and ".join(bounds) if bounds else "number"
    elif setting.type is int:
        text = "integer" if setting.at_least is None else f"integer >= {setting.at_least}"
    elif setting.type is bool:
        text = "`None`, `True` or `False`" if setting.nullable else "`True` or `False`"
    elif setting.type is str:
        text = ", ".join(show(choice) for choice in setting.choices)
    elif setting.name in TABLES:
        text = f"dict, [the `{setting.name}` table](#{setting.name})"
    else:
        text = setting.values or setting.type.__name__
    return f"{text} or `None`" if setting.nullable and setting.type in (float, int, str) else text


def table(name: str) -> str:
    """The Markdown table of the settings :data:`TABLES` names ``name``."""
    rows = []
    for setting in TABLES[name]:
        default = f"[below](#{setting.name})" if setting.name in TABLES else show(setting.default)
        cells = [f"`{setting.name}`", default, accepted(setting), setting.unit, setting.meaning]
        rows.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |\n")
    return HEADER + "".join(rows)


def rewrite(markdown: str) -> str:
    """``markdown`` with every config table region holding the table the declaration makes."""
    return REGION.sub(lambda m: m[1] + table(m[2]) + m[4], markdown)


def on_page_markdown(markdown: str, page, **kwargs: Any) -> str:
    if not REGION.search(markdown):
        return markdown
    generated = rewrite(markdown)
    if generated != markdown:
        logger.warning(
            "%s: its config tables differ from hmdp_gym/settings.py; run python docs/hooks/config_table.py",
            page.file.src_uri,
        )
    return generated


if __name__ == "__main__":
    PAGE.write_text(rewrite(PAGE.read_text()))
