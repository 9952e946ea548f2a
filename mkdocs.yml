# `make docs` builds docs/ into site/ (mkdocs, pinned in docs/requirements.txt).
site_name: tov_shared_control
docs_dir: docs
site_dir: site
use_directory_urls: false
nav:
  - Home: index.md
  - Evaluate and rank grasps: evaluate.md
  - Sessions, bags, replay and Foxglove: sessions.md
  - Real devices and real arms: devices.md
  - The method: method.md
  - Beyond the paper: beyond_the_paper.md
  - Reproducing the paper: reproducing.md
  - Performance: performance.md
  - Safety: safety.md
  - Development: development.md
  - Design: design.md
