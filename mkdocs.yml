# Documentation site: `.venv/bin/mkdocs build --strict` (the `docs` extra), `mkdocs serve` to preview.
# Offline-friendly: only the theme's built-in search and Python-Markdown extensions, nothing that
# needs the network at build time; fonts are the system's (no Google Fonts request).
site_name: roughcharge
site_description: Triboelectric charge of rough particles for CFD-DEM simulators, as a REST service
site_dir: build/site
docs_dir: docs
strict: true

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Getting started: index.md
  - The model: model.md
  - Architecture: architecture.md
  - Measured topographies: topography.md
  - Particle–particle collisions: particle-particle.md
  - REST service: service.md
  - Contracts: contracts.md
  - Guides:
      - Python client: guides/python-client.md
      - C/Fortran evaluator: guides/c-evaluator.md
      - Yade: guides/yade.md
      - OpenFOAM: guides/openfoam.md
      - LIGGGHTS: guides/liggghts.md
      - LAMMPS: guides/lammps.md
  - Validation: validation.md
  - Deployment: deployment.md
  - Benchmarks: benchmarks.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  # client READMEs are included, not copied (docs/guides/lammps.md)
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

# arithmatex (generic) leaves the TeX in \( \) / \[ \] spans; MathJax renders them in the browser.
# Without network the formulas stay readable as TeX.
extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
