"""Regenerate docs/scenario.md: ``python -m raccoonsim._gendocs > docs/scenario.md``."""

import sys

from .scenario import scenario_docs_markdown

if __name__ == "__main__":
    sys.stdout.write(scenario_docs_markdown())
