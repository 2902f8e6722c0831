# The documentation site: `make docs` (mkdocs build --strict: a warning or a broken internal
# link fails the build). docs/hooks.py generates the command reference, the file formats, the
# validation tables and the performance figures from the code at build time.
site_name: pstopt
site_description: Design-space optimisation of HST and power-split transmissions for wheel loaders
repo_name: pstopt
docs_dir: docs
site_dir: build/site
strict: true
exclude_docs: |
  hooks.py
  data/
  tutorial/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow

hooks:
  - docs/hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [build/pkgtree]   # laid out by docs/hooks.py (tools/pkgtree.py)
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            docstring_options:
              warn_unknown_params: false

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to guides:
      - Add units from another manufacturer: how-to/units.md
      - Fit a loss model to measured data: how-to/loss-model.md
      - Write an architecture: how-to/architecture.md
      - Choose the control: how-to/control.md
      - Import a measured log as a cycle: how-to/import-log.md
      - Run a study on PostgreSQL and Dask: how-to/scale-out.md
      - Your own catalogue (workspace): workspace.md
      - Explore a study's results: explore.md
  - Reference:
      - Command line: reference/cli.md
      - File formats: reference/formats.md
      - Study files: reference/studies.md
      - Results columns: reference/results.md
      - Python API: reference/api.md
  - Explanation:
      - Sizing norms: explanation/sizing.md
      - The quasi-static closed form: explanation/quasistatic.md
      - Architectures: explanation/architectures.md
      - Fuel: explanation/fuel.md
      - Engine-speed control: explanation/control.md
      - The converter machine: explanation/converter.md
      - The dynamic verifier: explanation/dynamic.md
      - Cycles: explanation/cycles.md
      - The search: explanation/search.md
  - Validation: validation.md
  - Performance: performance.md
  - Changelog: changelog.md
