# The design of record of robot3-posture as a site: `mkdocs build --strict` (into the git-ignored build/site/;
# tests/test_docs.py builds into a temporary folder) or `mkdocs serve`; install with `pip install -e '.[docs]'`.
# The FMU variable tables of fmus.md are generated at build time by the hook below; nothing of the build is
# written to a tracked file.
site_name: robot3-posture
site_description: Posture control of the CWRU hexapod Robot III (Nelson & Quinn) as CasADi, generated C, FMUs, Modelica pneumatics, an Exudyn plant and an fmpy co-simulation
docs_dir: docs
site_dir: build/site  # git-ignored, as every build output
exclude_docs: |
  hooks/
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
hooks:
  - docs/hooks/fmu_tables.py
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Architecture: architecture.md
  - Controller: controller.md
  - Walking: walking.md
  - Walking results: walking-results.md
  - Robot data: robot-data.md
  - Pneumatics: pneumatics.md
  - Co-simulation: cosimulation.md
  - FMUs: fmus.md
  - Whole system in other tools: whole-system.md
  - C API: c-api.md
  - Plant: plant.md
  - Logging: logging.md
  - Running on a target: target.md
  - Development: development.md
