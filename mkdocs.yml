# grasplog's documentation: .venv/bin/mkdocs build --strict (scripts/test.sh builds it;
# no network needed); .venv/bin/mkdocs serve to read it while editing.
site_name: grasplog
site_description: Simulated grasps recorded as MCAP, replayed offline for early abort and retry.
docs_dir: docs
site_dir: site
strict: true
theme:
  name: readthedocs
  navigation_depth: 3
nav:
  - Home: index.md
  - The command line: cli.md
  - The Python API: api.md
  - A session, and the grasp: concepts.md
  - The lock and the engine: lock.md
  - What the simulation gives: figures.md
  - Speed: speed.md
  - Reference:
      - File formats: file-format.md
      - Recording: recording.md
      - Replay: replay.md
      - Post-grasp: postgrasp.md
      - The grasp-motion study: study.md
      - The Rerun view: view.md
      - The HTML report: report.md
      - ROS 2 bags and LeRobot: interop.md
      - Architecture: architecture.md
      - Developing: developing.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # read statically from the tree; recorder/, replay/, analytics/ and schemas/ are
          # found by their folders (they install as grasplog.recorder, ..., pyproject.toml)
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            separate_signature: true
            show_signature_annotations: true
markdown_extensions:
  - toc:
      permalink: true
  - admonition
