"""Small fixes for the book build (a local Sphinx extension, loaded from _config.yml).

- sphinx-thebe registers its inline configuration script through the registry and the builder,
  so with Sphinx 7 every page carries it twice, and the second ``const`` declaration is a
  JavaScript error. Drop repeated scripts from each page.
"""


def _dedupe_scripts(app, pagename, templatename, context, doctree):
    seen, unique = set(), []
    for script in context.get("script_files", []):
        # the same script arrives once with filename None and once with "": compare what it runs
        key = (getattr(script, "filename", None) or "", tuple(sorted(getattr(script, "attributes", {}).items())))
        if key not in seen:
            seen.add(key)
            unique.append(script)
    context["script_files"] = unique


def setup(app):
    app.connect("html-page-context", _dedupe_scripts, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
