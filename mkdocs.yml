site_name: vtol-sitl
site_description: A MAVLink software-in-the-loop autopilot for the vertical axis of a VTOL UAV
docs_dir: docs
site_dir: build/site
strict: true
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - tables
  - admonition
  - attr_list
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Flying it:
      - Vehicles (vtol-sitl): flying.md
      - vtol-gcs: gcs-tools.md
      - pymavlink, MAVProxy, MAVSDK, QGroundControl: clients.md
      - Missions: missions.md
      - ArduCopter and PX4 identities: identities.md
      - Sensors and failsafes: sensors-failsafes.md
      - The IMU and its failures: imu.md
      - Logs (.tlog and .bin): logs.md
  - Studies:
      - The paper's reproduction: paper.md
      - Sweeps: sweeps.md
      - Performance: performance.md
  - Testing:
      - Your tests (the pytest plugin): pytest-plugin.md
      - The project's tests: development.md
  - Architecture: architecture.md
  - Reference:
      - Parameters: reference/parameters.md
      - Command-line options: reference/cli.md
      - API:
          - Flight core: reference/api/core.md
          - Flight core parts: reference/api/core-parts.md
          - Wire: reference/api/wire.md
          - Ground-station client: reference/api/client.md
          - Log readers: reference/api/logs.md
          - Plant: reference/api/plant.md
          - Closed loop: reference/api/closed-loop.md
          - pytest plugin: reference/api/pytest-plugin.md
