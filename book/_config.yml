# Jupyter Book 1.x configuration. Notebooks are executed beforehand by papermill (make book);
# the book only renders them, offline.
title: "flatfoot — a finite-element model of the flatfoot"
author: "the flatfoot developers"
copyright: "2026"
only_build_toc_files: true
execute:
  execute_notebooks: "off"
html:
  use_repository_button: false
  use_issues_button: false
  use_edit_page_button: false
  home_page_in_navbar: true
launch_buttons:
  notebook_interface: ""
  binderhub_url: ""
  thebe: false
sphinx:
  config:
    # Jupyter Book's default extensions without sphinx_thebe (it embeds a CDN address for live code, which an
    # offline book has no use for), plus MathJax served from the book itself.
    extensions:
      - sphinx_togglebutton
      - sphinx_copybutton
      - myst_nb
      - jupyter_book
      - sphinx_comments
      - sphinx_external_toc
      - sphinx_design
      - sphinx_book_theme
      - sphinx-mathjax-offline
      - sphinx.ext.autodoc     # book/api.md: the public API from its docstrings
      - sphinx.ext.napoleon    # numpydoc sections
    nb_output_stderr: remove
    autodoc_typehints: description
    autodoc_member_order: bysource
    napoleon_numpy_docstring: true
    html_show_sourcelink: false
    mathjax3_config:
      options:
        enableMenu: false
    suppress_warnings: ["mystnb.unknown_mime_type"]
