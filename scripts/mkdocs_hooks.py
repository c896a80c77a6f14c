"""mkdocs hooks of the documentation site (mkdocs.yml ``hooks:``).

The docstrings cross-reference in Sphinx's roles (``:func:`name```), which mkdocstrings
renders as the role's text before the code; the page shows only the code.
"""

from __future__ import annotations

import re

ROLE = re.compile(r":(?:mod|func|class|data|attr|meth|obj|exc|const):(?=<code>)")
"""A Sphinx role left before the code it introduced, in the rendered HTML."""


def on_page_content(html: str, **kwargs) -> str:
    return ROLE.sub("", html)
