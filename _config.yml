# Jupyter Book 1.x configuration (not 2.x: that is a different tool that ignores this file)
title: "minirt: real-time RL with pipelined networks"
author: minirt developers
copyright: "2026"
logo: ""
only_build_toc_files: true
exclude_patterns: [".venv/*", "_build/*", ".pytest_cache/*", "**/.ipynb_checkpoints/*", "README.md", "tests/*", "scripts/*", "results/*", ".ci/*"]

execute:
  execute_notebooks: 'off'   # the book shows the stored outputs; `make notebooks` refreshes them

html:
  use_repository_button: false
  use_issues_button: false
  home_page_in_navbar: true

sphinx:
  config:
    nb_output_stderr: remove          # library warnings never reach the page
    html_show_copyright: false
    myst_heading_anchors: 3
    suppress_warnings: ["mystnb.unknown_mime_type"]
  extra_extensions: []
