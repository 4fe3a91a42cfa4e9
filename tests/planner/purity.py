"""What a pure core drags in: import modules in a fresh interpreter, list what else got loaded."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Sequence

_CODE = """\
import importlib, json, sys
for name in json.loads(sys.argv[1]):
    importlib.import_module(name)
print(json.dumps([m for m in json.loads(sys.argv[2]) if m in sys.modules]))
"""


def loaded_with(modules: Sequence[str], unwanted: Sequence[str]) -> list[str]:
    """Which of ``unwanted`` are in ``sys.modules`` once ``modules`` are imported (in a fresh
    interpreter: this one has long imported everything)."""
    out = subprocess.run([sys.executable, "-c", _CODE, json.dumps(list(modules)),
                          json.dumps(list(unwanted))], capture_output=True, text=True,
                         timeout=60, check=True)
    return list(json.loads(out.stdout))
