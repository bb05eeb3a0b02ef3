"""Griffe extension: the docstrings' Sphinx roles become cross-references the build checks.

The package's docstrings are Sphinx style: ``:func:`hmdp_gym.lateral.quintic```, ``:class:`~x.Y```,
``:meth:`step``` and so on. mkdocstrings renders Markdown, where a role would show as text. Once
a package is loaded, this extension goes through every docstring (private objects' too) and
resolves each role's target as Python would from where the docstring stands: the object's
members, then its parents' (module names and imports included), or a dotted path from a top-level
package. It then rewrites the role:

- a public target becomes an mkdocs-autorefs link, ``[`quintic`][hmdp_gym.lateral.quintic]``: autorefs
  warns when no API page shows that object, which fails ``mkdocs build --strict``;
- a private target (a name with a leading underscore, which the API pages leave out) becomes
  code, ``` ``_view`` ```;
- a target that names nothing is a warning naming the file, the line and the role (so the strict
  build fails), and stays a link.

Sphinx forms kept: ``~path`` shows the last name only, ``!path`` is no link, ``title <path>``
shows the title. A literal block's ``::`` becomes ``:`` (its indented block is already Markdown's
code block). Two more Markdown fixes: ``[t0, t1] [m]`` (an interval, then a unit) would be a
Markdown reference link, so the second bracket is escaped; and ``:param a, b: text``, which the
Sphinx parser does not take, becomes one field per name; and a paragraph after the fields (which
ends the field list in reST, but which the parser would append to the last field) moves above
them.

Option ``unchecked``: modules whose roles are rendered as code and not checked (a module being
edited elsewhere whose references are known to be broken; empty it once they are fixed).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(
    r":(?:py:)?(?P<role>func|class|mod|meth|data|attr|obj|exc|const|function|method|module|attribute)"
    r":`(?P<target>[^`]+)`"
)
TITLED = re.compile(r"^(?P<title>.+?)\s*<(?P<path>[^<>]+)>$")
LITERAL = re.compile(r"(?<=\S)::[ \t]*$", re.MULTILINE)
ALONE_LITERAL = re.compile(r"^[ \t]*::[ \t]*\n", re.MULTILINE)
CODE = re.compile(r"(`+)(?:.+?)\1", re.DOTALL)
REFERENCE_LIKE = re.compile(r"\](\s?)\[")
MULTI_PARAM = re.compile(r"^:param (?P<names>[\w]+(?:,\s*[\w]+)+):(?P<text>.*)$")
FIELD = re.compile(r"^:(param|type|returns?|rtype|raises?|yields?|var|ivar|cvar)\b")
logger = griffe.get_logger("griffe_roles")


def split_target(target: str) -> tuple[str, str, bool]:
    """A role's target as (path, title, linked): ``~a.b`` -> ("a.b", "b", True)."""
    target = target.strip()
    titled = TITLED.match(target)
    if titled:
        return titled["path"].strip(), titled["title"], True
    path = target.lstrip("~!")
    title = path.rsplit(".", 1)[-1] if target.startswith("~") else path
    return path, title, not target.startswith("!")


def is_public(path: str) -> bool:
    """Whether every name of a dotted path is public (dunders count as public)."""
    return all(not name.startswith("_") or name.startswith("__") for name in path.split("."))


class SphinxRoles(griffe.Extension):
    """Resolve, check and rewrite the roles of every docstring of a package once it is loaded."""

    def __init__(self, unchecked: list[str] | None = None) -> None:
        self.unchecked = set(unchecked or ())
        self.loader: griffe.GriffeLoader | None = None
        self.loading: set[str] = set()

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        self.loader = loader
        self._walk(pkg)

    def _walk(self, obj: griffe.Object) -> None:
        if obj.docstring is not None:
            obj.docstring.value = self.rewrite(obj, obj.docstring.value)
        for member in list(obj.members.values()):
            if not member.is_alias:
                self._walk(member)

    def rewrite(self, obj: griffe.Object, text: str) -> str:
        """``obj``'s docstring ``text`` as Markdown, each role resolved and checked."""
        checked = obj.module.path not in self.unchecked
        # First, before the links exist: a role is a code span, so it is left alone.
        text = outside_code(text, lambda part: REFERENCE_LIKE.sub(r"]\1\\[", part))
        text = ROLE.sub(lambda m: self._role(obj, m, checked), text)
        text = ALONE_LITERAL.sub("", text)
        text = LITERAL.sub(":", text)
        return lift_paragraphs(split_params(text))

    def _role(self, obj: griffe.Object, match: re.Match[str], checked: bool) -> str:
        path, title, linked = split_target(match["target"])
        if not linked or not checked:
            return f"`{title}`"
        found = self.resolve(obj, path)
        if found is None:
            where = f"{obj.relative_filepath}:{obj.docstring.lineno if obj.docstring else 0}"
            logger.warning(f"{where}: {obj.path}: {match[0]} names nothing that exists")
            return f"[`{title}`][{path}]"
        if not is_public(found):
            return f"`{title}`"
        return f"[`{title}`][{found}]"

    def resolve(self, obj: griffe.Object, path: str) -> str | None:
        """The canonical path of what ``path`` names from ``obj``'s scope, or None."""
        first, _, rest = path.lstrip(".").partition(".")
        candidates = []
        try:
            candidates.append(obj.resolve(first) + (f".{rest}" if rest else ""))
        except griffe.NameResolutionError:
            pass
        candidates.append(path.lstrip("."))
        for candidate in candidates:
            found = self.lookup(candidate)
            if found is not None:
                return found
        return None

    def lookup(self, path: str) -> str | None:
        """The canonical path of the object at dotted ``path``, loading its package if needed."""
        names = path.split(".")
        target = self._package(names[0])
        for name in names[1:]:
            target = self._final(target)
            if target is None or name not in target.members:
                return None
            target = target.members[name]
        target = self._final(target)
        return None if target is None else target.path

    def _package(self, name: str) -> griffe.Object | None:
        collection = self.loader.modules_collection
        if name not in collection.members and name not in self.loading:
            self.loading.add(name)
            try:
                self.loader.load(name)
            except (ImportError, griffe.GriffeError):
                return None
        return collection.members.get(name)

    def _final(self, obj: griffe.Object | None) -> griffe.Object | None:
        """An alias's target (its package loaded if need be), or the object itself."""
        if obj is None or not obj.is_alias:
            return obj
        try:
            return obj.final_target
        except griffe.AliasResolutionError:
            if self._package(obj.target_path.split(".")[0]) is None:
                return None
            try:
                return obj.final_target
            except griffe.AliasResolutionError:
                return None


def outside_code(text: str, change) -> str:
    """``text`` with ``change`` applied to everything outside its inline code spans."""
    parts, last = [], 0
    for match in CODE.finditer(text):
        parts += [change(text[last : match.start()]), match[0]]
        last = match.end()
    return "".join([*parts, change(text[last:])])


def split_params(text: str) -> str:
    """``:param a, b: text`` (with its continuation lines) as one ``:param`` field per name."""
    lines, out, i = text.split("\n"), [], 0
    while i < len(lines):
        match = MULTI_PARAM.match(lines[i])
        if not match:
            out.append(lines[i])
            i += 1
            continue
        end = i + 1
        while end < len(lines) and lines[end].startswith((" ", "\t")):
            end += 1
        for name in re.split(r",\s*", match["names"]):
            out += [f":param {name}:{match['text']}", *lines[i + 1 : end]]
        i = end
    return "\n".join(out)


def lift_paragraphs(text: str) -> str:
    """Paragraphs that follow a docstring's field list, moved above its first field."""
    lines = text.split("\n")
    first = next((i for i, line in enumerate(lines) if FIELD.match(line)), None)
    if first is None:
        return text
    fields, after, in_field = [], [], True
    for i, line in enumerate(lines[first:], start=first):
        if FIELD.match(line):
            in_field = True
        elif line and not line[0].isspace() and lines[i - 1] == "":
            in_field = False
        (fields if in_field or not line else after).append(line)
    if not after:
        return text
    return "\n".join([*lines[:first], *after, "", *fields]).rstrip("\n")
