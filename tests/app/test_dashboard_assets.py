"""The dashboard's scripts as a browser gets them, without a browser (the app in this process):
index.html loads only same-origin scripts and styles, its entry as an ES module; every module
the entry reaches through its imports is served from /dashboard/static as JavaScript (a module
of another type does not run), is named by a relative path (no bundler, no import map, nothing
from another origin), and no module writes HTML (the views build DOM nodes and text)."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urljoin, urlsplit

import pytest
from starlette.testclient import TestClient

from app.dashboard.routes import STATIC
from app.main import create_app
from app.settings import Settings

ENTRY = "/dashboard/static/dashboard.js"
# static imports: `import ... from "x"`, `export ... from "x"`, `import "x"`; and import()
FROM = re.compile(r"""\bfrom\s*["']([^"']+)["']|^\s*import\s*["']([^"']+)["']""", re.M)
DYNAMIC = re.compile(r"\bimport\s*\(")
WRITES_HTML = re.compile(r"\.(?:inner|outer)HTML\s*\+?=|insertAdjacentHTML|document\.write")


class Tags(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.inline: list[str] = []  # the text of <script> elements
        self._in_script = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, dict(attrs)))
        self._in_script = tag == "script"

    def handle_endtag(self, tag: str) -> None:
        self._in_script = False

    def handle_data(self, data: str) -> None:
        if self._in_script and data.strip():
            self.inline.append(data)


def same_origin(url: str) -> bool:
    parts = urlsplit(url)
    return url.startswith("/") and not url.startswith("//") and not parts.scheme


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    data_dir = tmp_path_factory.mktemp("hierctl-assets")
    return TestClient(create_app(Settings(startup_tasks=False, data_dir=data_dir)))


def test_the_page_loads_only_same_origin_scripts_its_entry_a_module(client) -> None:
    page = client.get("/")
    assert page.status_code == 200
    html = Tags()
    html.feed(page.text)
    scripts = [a for t, a in html.tags if t == "script"]
    assert scripts and all(a.get("src") and same_origin(a["src"]) for a in scripts), scripts
    assert not html.inline  # no inline script: a CSP of script-src 'self' would allow the page
    (entry,) = [a for a in scripts if a.get("type") == "module"]
    assert entry["src"] == ENTRY
    links = [a["href"] for t, a in html.tags if t == "link" and a.get("href")]
    assert all(same_origin(h) or h.startswith("data:") for h in links), links
    # every module is preloaded beside the entry (not found one import level after another)
    preloads = {a["href"] for t, a in html.tags if t == "link" and a.get("rel") == "modulepreload"}
    files = {"/dashboard/static/" + p.relative_to(STATIC).as_posix() for p in STATIC.rglob("*.js")}
    assert preloads == files - {ENTRY}


def test_every_module_is_served_as_javascript_from_the_static_folder(client) -> None:
    seen: set[str] = set()
    todo = [ENTRY]
    while todo:
        url = todo.pop()
        if url in seen:
            continue
        seen.add(url)
        r = client.get(url)
        assert r.status_code == 200, url
        assert r.headers["content-type"].startswith("text/javascript"), (url, r.headers)
        assert not DYNAMIC.search(r.text), url
        for m in FROM.finditer(r.text):
            spec = m.group(1) or m.group(2)
            assert spec.startswith(("./", "../")), (url, spec)  # relative: same origin, no map
            target = urljoin(url, spec)
            assert target.startswith("/dashboard/static/") and target.endswith(".js"), target
            todo.append(target)
    files = {"/dashboard/static/" + p.relative_to(STATIC).as_posix() for p in STATIC.rglob("*.js")}
    assert seen == files  # each module file is reached from the entry, none is left over
    assert len(files) > 5  # the views are modules of their own


def test_no_module_writes_html() -> None:
    for path in sorted(Path(STATIC).rglob("*.js")):
        text = re.sub(r"//[^\n]*", "", path.read_text())  # comments may name what is avoided
        assert not WRITES_HTML.search(text), path
