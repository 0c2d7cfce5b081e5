# Jupyter Book 1.x configuration (not 2.x: that is a different tool that ignores this file)
title: "minirt: real-time RL with pipelined networks"
author: minirt developers
copyright: "2026"
logo: ""
only_build_toc_files: true
exclude_patterns: [".venv/*", "_build/*", ".pytest_cache/*", "**/.ipynb_checkpoints/*", "README.md", "tests/*",
                   "scripts/*", "results/*", ".ci/*", "_assets/*", "book/_ext/*", "_config_student.yml", "_toc_student.yml", "runs/*", "configs/*"]

execute:
  execute_notebooks: 'off'   # the book shows the stored outputs; `make notebooks` refreshes them

bibtex_bibfiles:
  - book/references.bib

# The public repository of the project: launch buttons (Colab, Binder) and the first cell of
# every notebook clone it. Change it here if the project moves.
repository:
  url: https://github.com/minirt/minirt
  branch: main

launch_buttons:
  notebook_interface: classic
  binderhub_url: https://mybinder.org
  colab_url: https://colab.research.google.com

html:
  use_repository_button: true
  use_issues_button: false
  home_page_in_navbar: true

sphinx:
  local_extensions:
    minirt_book: book/_ext
  extra_extensions:
    - sphinx.ext.autodoc
    - sphinx.ext.autosummary
    - sphinx.ext.napoleon
    - sphinx_exercise
  config:
    nb_output_stderr: remove          # library warnings never reach the page
    nb_merge_streams: true            # one box per cell for its printout, not one per write
    html_show_copyright: false
    myst_heading_anchors: 3
    suppress_warnings: ["mystnb.unknown_mime_type"]
    # JavaScript from the book's own _static (scripts/fetch_assets.py), never from a CDN,
    # so the book works offline.
    html_static_path: ["_assets"]   # not _static: Jupyter Book would add every .js in it to every page
    html_css_files: ["minirt.css"]  # results tables that fit the column
    mathjax_path: vendor/mathjax/es5/tex-chtml.js
    nb_ipywidgets_js:
      minirt-mathjax-hub-shim.js: {}
      vendor/requirejs/require.js: {}
      minirt-require-config.js: {}
      vendor/html-manager/dist/embed-amd.js: {}
    # The API reference: signatures without type hints (the docstrings give shapes and types),
    # members in source order.
    autodoc_typehints: none
    autodoc_member_order: bysource
    autodoc_default_options: {members: true}
    autodoc_inherit_docstrings: false
    # base classes from other libraries, named in signatures and bases but not documented here
    nitpick_ignore_regex:
      - [py:class, "(gymnasium|torch|numpy|np|nn)\\..*"]
      - [py:class, "(Module|Tensor|Generator)"]
    napoleon_google_docstring: true
    napoleon_numpy_docstring: false
    bibtex_reference_style: author_year
    # `make book-student` sets this to true: the edition without solutions.
    hide_solutions: false
