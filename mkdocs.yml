# The documentation site: `make docs` (writes site/), `make test` builds it with --strict.
site_name: gearpi
site_description: Response PDF of a spur gear pair under filtered noise by path integration, verified against Monte Carlo
docs_dir: docs
site_dir: site
use_directory_urls: false   # plain .html files: the site opens from the disk as well
validation:                 # with --strict, a broken link or anchor fails the build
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
  font: false              # no Google Fonts: the site works offline
  palette:
    primary: blue grey
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py           # CLI and config reference from the code, the benchmark pages, MathJax
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
extra_javascript:
  - javascripts/mathjax-config.js
  - javascripts/mathjax/tex-svg.js
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - The model: model.md
      - The methods: methods.md
      - The result file: results.md
      - First passage: first-passage.md
      - Physical units: physical.md
      - Reproducing the paper: paper.md
  - Gallery:
      - gallery/index.md
      - A first run: gallery/first_run.md
      - P(contact loss) over a sweep: gallery/contact_loss_sweep.md
      - A physical gear: gallery/physical_gear.md
      - A steady state: gallery/steady_state.md
      - PI against MCS: gallery/compare_mcs.md
  - Validation:
      - Accuracy: validation.md
      - Benchmarks (full): benchmarks.md
  - Reference:
      - Command line: reference/cli.md
      - Configuration: reference/config.md
      - Python API:
          - Solving: api/solve.md
          - Configuration: api/config.md
          - Problem: api/problem.md
          - Errors: api/errors.md
          - Model: api/model.md
          - Results and units: api/results.md
          - Reliability and distances: api/analysis.md
          - Figures: api/plot.md
  - About:
      - Contributing and tools: about.md
      - Changelog: changelog.md
