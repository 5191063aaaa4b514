"""Reading a report back with Python's own HTML parser, and the checks every report passes."""

import base64
import re
from html.parser import HTMLParser
from pathlib import Path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
URL_ATTRIBUTES = ("src", "href", "srcset", "action", "data", "poster", "background", "formaction")


class Page(HTMLParser):
    """A parsed page: every start tag with its attributes, the text inside each element
    that has an id, each table's rows of cells (attributes and text), scripts and styles."""

    def __init__(self, source: str) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict]] = []
        self.tables: dict[str, list[list[tuple[dict, str]]]] = {}
        self.row_attrs: dict[str, list[dict]] = {}
        self.texts: dict[str, str] = {}  # the text of h1, pre and title (one each)
        self.scripts: list[str] = []
        self.styles: list[str] = []
        self._table: str | None = None
        self._cell: tuple[dict, list[str]] | None = None
        self._open: list[str] = []
        self.feed(source)
        self.close()

    def handle_starttag(self, tag, attrs):
        attributes = dict(attrs)
        self.tags.append((tag, attributes))
        self._open.append(tag)
        if tag == "table":
            self._table = attributes.get("id", f"table{len(self.tables)}")
            self.tables[self._table], self.row_attrs[self._table] = [], []
        elif tag == "tr" and self._table is not None:
            self.tables[self._table].append([])
            self.row_attrs[self._table].append(attributes)
        elif tag in ("td", "th") and self._table is not None:
            self._cell = (attributes, [])

    def handle_endtag(self, tag):
        if self._open and self._open[-1] == tag:
            self._open.pop()
        if tag in ("td", "th") and self._cell is not None:
            attributes, parts = self._cell
            self.tables[self._table][-1].append((attributes, "".join(parts).strip()))
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[1].append(data)
        current = self._open[-1] if self._open else None
        if current == "script":
            self.scripts.append(data)
        elif current == "style":
            self.styles.append(data)
        elif current in ("h1", "pre", "title"):
            self.texts[current] = self.texts.get(current, "") + data


def parse(path: Path) -> Page:
    return Page(path.read_text(encoding="utf-8"))


def png_images(page: Page) -> list[bytes]:
    """The decoded images of every ``<img>``; each must be a base64 PNG data URI."""
    images = []
    for tag, attributes in page.tags:
        if tag == "img":
            prefix = "data:image/png;base64,"
            assert attributes["src"].startswith(prefix), attributes["src"][:40]
            images.append(base64.b64decode(attributes["src"][len(prefix) :], validate=True))
    return images


def assert_self_contained(page: Page) -> None:
    """Nothing the page refers to lies outside it but relative links: no URL with a scheme
    or a host (``http:``, ``https:``, ``//``, ...) in any attribute, no ``<link>``, no
    script or style loaded from elsewhere, no ``url(`` or ``@import`` in the styles, and
    every image an inline PNG."""
    for tag, attributes in page.tags:
        assert tag not in ("link", "iframe", "object", "embed", "base"), tag
        for name in URL_ATTRIBUTES:
            value = attributes.get(name)
            if value is None or (tag == "img" and name == "src"):
                continue
            assert not re.match(r"^\s*([a-zA-Z][a-zA-Z0-9+.-]*:|//)", value), (tag, name, value)
        if tag == "script":
            assert "src" not in attributes
    for css in page.styles:
        assert "url(" not in css and "@import" not in css
    for script in page.scripts:
        for word in ("fetch(", "XMLHttpRequest", "WebSocket", "import(", "http:", "https:"):
            assert word not in script, word
    for png in png_images(page):
        assert png.startswith(PNG_SIGNATURE)


def cell_value(attributes: dict) -> float | None:
    """A number cell's exact value (None where it shows none)."""
    text = attributes["data-value"]
    return None if text == "" else float(text)
