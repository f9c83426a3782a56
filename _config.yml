# Jupyter Book 1 configuration (Jupyter Book 2 ignores this file: stay on jupyter-book<2).
# The notebooks are executed beforehand by papermill (`make book` runs
# `python -m topicutils.report.execute`) into book/notebooks/; the book renders those outputs.
title: "Let's move on — a reproduction"
author: The topic-change book contributors
copyright: "2026"
logo: ""
only_build_toc_files: true
exclude_patterns: [".*", ".*/**", "data/**", "results/**", "notebooks/**", "tests/**", "topicutils/**", "benchmarks/**", "README.md", "**/.ipynb_checkpoints"]

execute:
  execute_notebooks: "off"  # quoted: an unquoted off is YAML's false

html:
  use_repository_button: false
  home_page_in_navbar: true

repository:
  path_to_book: .
  branch: main

sphinx:
  config:
    html_show_copyright: false
    nb_merge_streams: true
    suppress_warnings: ["mystnb.unknown_mime_type"]
