"""Put the book's JavaScript in ``_assets/vendor/`` (served as ``_static/vendor/``) so the book works offline.

    python scripts/fetch_assets.py

MathJax (the maths), RequireJS and the Jupyter widget manager (the embedded widget state) are
fetched once from the npm registry as the pinned package tarballs below, checked against their
sha512 integrity (as npm records it), and the files the book needs are extracted. ``_config.yml``
points Sphinx and myst-nb at these copies instead of a CDN. Idempotent: a package already in
place (its version file matches) is left alone.
"""
from __future__ import annotations

import base64
import hashlib
import io
import shutil
import sys
import tarfile
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENDOR = ROOT / "_assets" / "vendor"  # copied to _static/vendor by Sphinx (html_static_path)

PACKAGES = {
    # name: (version, integrity, files to keep (prefixes inside the package), target folder)
    "mathjax": ("3.2.2", "sha512-Bt+SSVU8eBG27zChVewOicYs7Xsdt40qm4+UpHyX7k0/O9NliPc+x77k1/FEsPsjKPZGJvtRZM1vO+geW0OhGw==",
                ("es5/tex-chtml.js", "es5/input/", "es5/output/chtml", "es5/ui/", "es5/a11y/", "es5/adaptors/",
                 "LICENSE"), "mathjax"),
    "@jupyter-widgets/html-manager": (
        "1.0.15", "sha512-5thBIV6ymNgmPVOHvzx+gGy8ZSKmSazhtGw4/c4xJDVzRhG9PTeQsRjF3FUTopvFi//SABeNz1yp47bCrJ3CQA==",
        ("dist/embed-amd.js", "dist/*.woff", "dist/*.woff2", "dist/*.ttf", "dist/*.eot", "dist/*.svg", "LICENSE"),
        "html-manager"),
    "requirejs": ("2.3.8", "sha512-7/cTSLOdYkNBNJcDMWf+luFvMriVm7eYxp4BcFCsAX0wF421Vyce5SXP17c+Jd5otXKGNehIonFlyQXSowL6Mw==",
                  ("require.js", "LICENSE"), "requirejs"),
}


def _wanted(path: str, keep) -> bool:
    for pattern in keep:
        if "*" in pattern:
            folder, suffix = pattern.split("*")
            if path.startswith(folder) and path.endswith(suffix) and "/" not in path[len(folder):]:
                return True
        elif path == pattern or (pattern.endswith("/") and path.startswith(pattern)) or path.startswith(pattern + "/"):
            return True
    return False


def fetch(name: str, version: str, integrity: str, keep, folder: str) -> None:
    target = VENDOR / folder
    stamp = target / ".version"
    if stamp.exists() and stamp.read_text() == f"{name}@{version}":
        return
    url = f"https://registry.npmjs.org/{name}/-/{name.split('/')[-1]}-{version}.tgz"
    data = urllib.request.urlopen(url, timeout=120).read()
    digest = "sha512-" + base64.b64encode(hashlib.sha512(data).digest()).decode()
    if digest != integrity:
        raise SystemExit(f"{name}@{version}: integrity mismatch ({digest} != {integrity})")
    tmp = target.with_name(target.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        for member in tar.getmembers():
            inner = member.name.split("/", 1)[1] if "/" in member.name else member.name  # drop "package/"
            if member.isfile() and _wanted(inner, keep):
                out = tmp / inner
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_bytes(tar.extractfile(member).read())
    (tmp / ".version").write_text(f"{name}@{version}")
    shutil.rmtree(target, ignore_errors=True)
    tmp.rename(target)
    print(f"{name}@{version} -> {target.relative_to(ROOT)}", file=sys.stderr)


if __name__ == "__main__":
    for pkg, (ver, sri, files, dest) in PACKAGES.items():
        fetch(pkg, ver, sri, files, dest)
