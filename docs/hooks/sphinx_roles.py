"""MkDocs hook: the docstrings' Sphinx roles as links in the API reference.

The code's docstrings cross-reference with Sphinx roles (:func:`mssbcr.evaluate`, :class:`~mssbcr.Result`,
:meth:`MethodSpec.warm_up <mssbcr.registry.MethodSpec.warm_up>`), which mkdocstrings renders as the role's
text followed by inline code. This hook turns each into an optional autorefs reference: a link where the
object is on the site (a short name is looked up under ``mssbcr.``), plain code where it is not, never a
warning. ``~`` shows the last part of the path only, as in Sphinx.
"""

from __future__ import annotations

import re

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|attr|data|exc|obj|const|type):<code>([^<]+)</code>")
_TITLED = re.compile(r"^(.*?)\s*&lt;([\w.]+)&gt;$")


def _reference(match: re.Match) -> str:
    text = match.group(1).strip()
    titled = _TITLED.match(text)
    if titled:
        title, target = titled.groups()
    elif text.startswith("~"):
        target = text[1:]
        title = target.rsplit(".", 1)[-1]
    else:
        title = target = text
    target = target.rstrip("()")
    if not target.startswith("mssbcr") and not target.startswith("solvers"):
        target = f"mssbcr.{target}"
    return f'<autoref identifier="{target}" optional><code>{title}</code></autoref>'


def on_page_content(html, page, config, files):
    return _ROLE.sub(_reference, html)
