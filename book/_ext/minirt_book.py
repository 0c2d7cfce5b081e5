"""Small fixes for the book build (a local Sphinx extension, loaded from _config.yml).

- sphinx-thebe registers its inline configuration script through the registry and the builder,
  so with Sphinx 7 every page carries it twice, and the second ``const`` declaration is a
  JavaScript error. Drop repeated scripts from each page.
- The repository's address lives in ``_config.yml`` (``repository.url``) only: pages write
  ``@REPOSITORY@`` (code blocks included), and the build puts the address in.
"""

PLACEHOLDER = "@REPOSITORY@"


def _repository(app, docname, source):
    url = app.config.html_theme_options.get("repository_url", "")
    if source and PLACEHOLDER in source[0]:
        if not url:
            raise ValueError(f"{docname} uses {PLACEHOLDER} but _config.yml names no repository.url")
        source[0] = source[0].replace(PLACEHOLDER, url)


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
    app.connect("source-read", _repository)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
