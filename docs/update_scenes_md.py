"""Regenerate the key tables of docs/scenes.md from the scene dataclasses: python docs/update_scenes_md.py"""

import subprocess
import sys
from pathlib import Path

doc = Path(__file__).with_name("scenes.md")
text = doc.read_text()
head = text[: text.index("### `[device]`")]
tables = subprocess.run([sys.executable, "-m", "dynsim.cli", "keys", "--markdown"], capture_output=True, text=True,
                        check=True).stdout
doc.write_text(head + tables)
