site_name: hlstab
site_description: Certified stability of electromagnetically suspended vehicles on flexible guideways
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true

# The formulas of model.md: the page builds offline (arithmatex only marks them up); a browser
# renders them with MathJax, loaded from the CDN (without it the TeX source shows).
extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_submodules: false
            show_root_heading: false
            members_order: source
            heading_level: 2
            filters: ["!^_"]

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - The model: model.md
  - Method and certification: method.md
  - Using hlstab:
      - Stability maps: sweep.md
      - Simulation: simulation.md
      - Hopf criticality: hopf.md
      - Outcome maps: atlas.md
      - Periodic orbits: cycles.md
      - Critical disturbances and gain design: basin.md
      - Charts: charts.md
      - Comparison models: comparison.md
      - Several magnets: magnets.md
      - Simulating several magnets: magnets-simulation.md
      - Dask: dask.md
  - Gallery: gallery.md
  - Reference:
      - Config reference: config.md
      - File layouts: files.md
  - Accuracy and speed:
      - Accuracy and speed: accuracy.md
      - Eigenvalue speed: speed.md
      - "Periodic orbits: two methods": cycles-methods.md
  - Differences from the published study: differences.md
  - Python API:
      - Overview and examples: python.md
      - hlstab: api/hlstab.md
      - hlstab.config: api/config.md
      - hlstab.model: api/model.md
      - hlstab.linear: api/linear.md
      - hlstab.nonlinear: api/nonlinear.md
      - hlstab.runs: api/runs.md
      - hlstab.results: api/results.md
      - hlstab.plot: api/plot.md
  - Development: development.md
