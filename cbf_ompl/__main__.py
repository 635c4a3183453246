"""``python -m cbf_ompl``: the same entry point as the ``cbf-ompl`` command."""

from __future__ import annotations

from cbf_ompl.app.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
