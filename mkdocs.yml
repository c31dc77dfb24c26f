# The user guide: `mkdocs build --strict` (CI runs it; see .ci/run). Themes that ship with mkdocs
# only, and nothing loaded from the internet, so the site builds and reads offline.
site_name: cycletime
site_description: Minimum cycle time planning for drilling and spot-welding robots.
docs_dir: docs
use_directory_urls: false   # plain .html files: the built site also reads from file://
strict: true

theme:
  name: readthedocs
  highlightjs: false        # highlight.js would come from a CDN
  navigation_depth: 3

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition

# Links to missing pages or anchors are warnings, which strict mode turns into errors.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Limitations: limitations.md
  - Using it:
      - Command line: cli.md
      - Python library: library.md
      - REST API: rest-api.md
  - Reference:
      - Task document: tasks.md
      - Result document: results.md
      - Robots: robots.md
  - Topics:
      - Six-axis robots and tool axes: six-axis.md
      - Cells and clearance: cell.md
      - 3-D view and plan picture: view.md
      - Large cells: large-cells.md
      - Controller programs: export.md
  - Operations:
      - Settings: operations/settings.md
      - How jobs run: operations/jobs.md
      - Docker and compose: operations/docker.md
      - Scale out with Dask: operations/scale-out.md
  - Reliability: reliability.md
  - Benchmarks: benchmarks.md
  - Internals:
      - Architecture: architecture.md
      - Design notes: design-notes.md
      - Development and testing: development.md
