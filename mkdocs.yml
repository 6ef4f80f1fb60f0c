site_name: microdex
site_description: Dexterous in-hand micro-manipulation with compliant fingers
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  font: false  # no web fonts: the site works offline
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_root_heading: true
            show_source: false
            members_order: source
            show_if_no_docstring: true
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2
            filters: ["!^_"]
            show_submodules: true  # a new module is in the reference by itself
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Equations: equations.md
  - How-to and background:
      - Design rules: design-rules.md
      - Planner: planner.md
      - Simulator: simulator.md
      - Campaigns: campaign.md
      - Calibration: calibration.md
      - Station: station.md
      - Closed loop: closed_loop.md
      - Report: report.md
      - Web interface: web.md
      - Limits: limits.md
      - Conventions: conventions.md
      - Architecture: architecture.md
  - API reference:
      - api/index.md
      - microdex.model: api/model.md
      - microdex.io: api/io.md
      - microdex.mechanics: api/mechanics.md
      - microdex.design: api/design.md
      - microdex.planning: api/planning.md
      - microdex.sim: api/sim.md
      - microdex.campaign: api/campaign.md
      - microdex.calibration: api/calibration.md
      - microdex.vision: api/vision.md
      - microdex.closedloop: api/closedloop.md
      - microdex.station: api/station.md
      - microdex.viz: api/viz.md
      - microdex.web: api/web.md
      - Utilities: api/utilities.md
