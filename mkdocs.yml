site_name: mssbcr
site_description: >-
  Multi-Subset Selection with Budget-Constrained Routing: exact, heuristic and learned (GRIP) solvers for the
  team orienteering problem with per-agent depots and budgets, behind one solve() and one checker.
docs_dir: docs
# under build/ (ignored by git): the repository stays clean after `mkdocs build`
site_dir: build/site
strict: true
exclude_docs: |
  hooks/
hooks:
  - docs/hooks/repo_files.py
  - docs/hooks/sphinx_roles.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            docstring_section_style: list
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The problem model and its promises: model.md
  - Choosing a method: methods.md
  - The command line: cli.md
  - File formats: formats.md
  - GRIP, the learned solver: grip.md
  - Exact solvers and certificates: exact.md
  - Batch solving and Dask: batch.md
  - Scale-out in detail: scale-out.md
  - City scale: city-scale.md
  - Reproducing the paper: paper.md
  - Results: results.md
  - Contributing: contributing.md
  - API reference:
      - Overview: api/index.md
      - Instances and solutions: api/model.md
      - Solving: api/solving.md
      - Files: api/io.md
      - Modules: api/modules.md
      - Errors: api/errors.md
