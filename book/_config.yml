# Jupyter Book 1.x (Sphinx based) configuration of the crm site.
# Build it with `python scripts/build_book.py` (it generates the API, world and chapter pages
# and the table of contents first); see book/README.md.
title: crm
author: the crm contributors
copyright: "2025"
logo: ""
only_build_toc_files: true
exclude_patterns: [_build, Thumbs.db, .DS_Store, "**.ipynb_checkpoints", README.md]

execute:
  # The chapters show the outputs committed in notebooks/; the book never re-runs them
  # (the test suite does, with nbmake).
  execute_notebooks: "off"

parse:
  myst_enable_extensions: [colon_fence, dollarmath, amsmath, deflist, substitution]
  myst_dmath_double_inline: true

html:
  favicon: ""
  use_edit_page_button: false
  # the repository's URL comes from pyproject.toml's [project.urls] (scripts/build_book.py
  # writes it into _config.generated.yml, which is what jupyter-book reads)
  use_repository_button: true
  use_issues_button: false
  use_multitoc_numbering: true
  home_page_in_navbar: true
  extra_footer: "Chapters show the outputs committed with the notebooks; nothing on this site loads from the internet."
  analytics:
    plausible_analytics_domain: ""
    google_analytics_id: ""
  comments:
    hypothesis: false
    utterances: false

# launch buttons are links (the page loads nothing from them): Binder builds the repository
# with binder/requirements.txt; Colab opens the chapter from GitHub, and its first code cell
# installs crm there. thebe (live code on the page) stays off: it loads scripts from a CDN.
launch_buttons:
  notebook_interface: jupyterlab
  binderhub_url: "https://mybinder.org"
  jupyterhub_url: ""
  thebe: false
  colab_url: "https://colab.research.google.com"
  deepnote_url: ""

repository:
  url: ""  # filled in from pyproject.toml's [project.urls] Repository by the build
  # the chapters' pages are notebooks/NN_*.ipynb, at the same path in the repository (the
  # launch buttons open that path); the repository button links the repository's top
  path_to_book: ""
  branch: main

latex:
  latex_documents:
    targetname: crm.tex

sphinx:
  extra_extensions:
    - sphinx.ext.autodoc
    - sphinx.ext.napoleon
    - sphinx.ext.viewcode
    # MathJax 3 served from _static/mathjax (no CDN): the PyPI package ships the files.
    - sphinx-mathjax-offline
  local_extensions:
    crm_book: _ext
  config:
    mathjax_path: mathjax/tex-chtml.js
    # myst-nb would add require.js and the widget manager from a CDN to pages with widget
    # state; the chapters keep static outputs instead.
    nb_ipywidgets_js: {}
    nb_merge_streams: true
    # Markdown outputs (the summary tables of 07/08) are parsed as MyST, which has tables;
    # myst-nb's default, CommonMark, shows them as lines of pipes
    nb_render_markdown_format: myst
    napoleon_google_docstring: true
    napoleon_numpy_docstring: false
    napoleon_use_rtype: false
    napoleon_use_ivar: true
    autodoc_member_order: bysource
    autodoc_typehints: signature
    autodoc_preserve_defaults: true
    autodoc_class_signature: mixed
    add_module_names: false
    toc_object_entries_show_parents: hide
    numfig: false
    html_show_sourcelink: false
    html_last_updated_fmt: null
    html_show_copyright: false
    suppress_warnings: []
    html_theme_options:
      use_download_button: true
      use_fullscreen_button: true
      show_toc_level: 2
      navigation_with_keys: false
      home_page_in_toc: true
      repository_url: ""  # filled in by the build, as repository.url
    html_context:
      default_mode: light  # an explicit mode: pydata-sphinx-theme logs a console error on an empty one
    html_static_path: [_static]
    html_css_files: [crm.css]
