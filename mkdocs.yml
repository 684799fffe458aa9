site_name: jaxsnake
site_description: Differentiable nonholonomic mechanics of the snakeboard, in JAX
repo_name: jaxsnake
docs_dir: docs
strict: true
exclude_docs: |
  _hooks/

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

hooks:
  - docs/_hooks/jaxsnake_docs.py

plugins:
  - search
  - mkdocs-jupyter:
      execute: false
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            extensions:
              - griffe_public_redundant_aliases
              - docs/_hooks/griffe_markdown_lists.py
            filters: public
            members_order: source
            show_submodules: false
            show_root_heading: false
            show_root_full_path: true
            show_signature_annotations: false
            separate_signature: true
            heading_level: 2
            show_source: false
            summary: true
            show_if_no_docstring: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Physics: physics.md
  - API reference:
      - api/index.md
      - Mechanics: api/mechanics.md
      - Systems: api/systems.md
      - Inputs: api/inputs.md
      - Simulation: api/simulation.md
      - Optimisation: api/optimize.md
      - Analysis: api/analysis.md
      - Plotting and front ends: api/front-ends.md
  - Command line: cli.md
  - Benchmarks: benchmarks.md
  - Adding a system: adding-a-system.md
  # Filled by docs/_hooks/jaxsnake_docs.py with every notebooks/*.ipynb, in name order.
  - Examples: []
