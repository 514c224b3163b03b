"""``/docs`` (Swagger UI) and ``/redoc`` reference only assets the service serves itself: the
pages work on a cluster without internet (no CDN, no online validator badge)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from roughcharge.service.api.app import create_app
from roughcharge.service.api.settings import get_settings

_URL = re.compile(r"""(?:src|href|spec-url)\s*=\s*["']([^"']+)["']|url:\s*'([^']+)'""")


@pytest.mark.parametrize(
    ("page", "marker"),
    [("/docs", "SwaggerUIBundle"), ("/redoc", "Redoc")],
)
def test_doc_pages_use_local_assets_only(tmp_path: Path, page: str, marker: str) -> None:
    app = create_app(get_settings(store=tmp_path, workers=0))
    with TestClient(app) as tc:
        r = tc.get(page)
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
        html = r.text
        urls = [a or b for a, b in _URL.findall(html)]
        assert urls, html
        assert "//" not in "".join(urls), f"{page} references a remote asset: {urls}"
        assert "fonts.googleapis" not in html and "cdn" not in html.lower()
        scripts = []
        for url in urls:
            asset = tc.get(url)
            assert asset.status_code == 200, url
            assert len(asset.content) > 100, url
            if url.endswith(".js"):
                scripts.append(asset.text)
                assert "https://cdn" not in asset.text, f"{url} fetches from a CDN"
        assert any(marker in text for text in scripts)
        assert "/openapi.json" in urls
        if page == "/docs":
            assert '"validatorUrl": null' in html
