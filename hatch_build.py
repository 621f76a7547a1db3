"""Build hook: compile the translation catalogs (.po -> .mo) into the wheel.

Run by hatchling for every wheel, editable ones included (``sh dl`` installs with
``pip install -e``): the ``.mo`` files are written beside their ``.po`` in
``src/dynalab/locale`` (git-ignored, listed as wheel artifacts in pyproject.toml).
Babel, a build requirement only, does the compiling (``tools/catalog.py``).
"""

import importlib.util
from pathlib import Path

from hatchling.builders.hooks.plugin.interface import BuildHookInterface


class CatalogBuildHook(BuildHookInterface):
    PLUGIN_NAME = "custom"

    def initialize(self, version, build_data):
        if self.target_name != "wheel":
            return
        path = Path(self.root) / "tools" / "catalog.py"
        spec = importlib.util.spec_from_file_location("dynalab_catalog_tool", path)
        catalog = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(catalog)
        catalog.compile_all()
