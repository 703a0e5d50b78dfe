"""The suite's safety net: a test that hangs fails after pyproject's `timeout` (pytest-timeout)
instead of holding the whole run."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_the_configured_timeout_is_active():
    out = subprocess.run([sys.executable, "-m", "pytest", "--co", "-q", "-p", "no:dash", "tests/test_timeout.py"],
                         cwd=REPO, capture_output=True, text=True)  # fmt: skip
    assert "Unknown config option: timeout" not in out.stdout + out.stderr


def test_a_hanging_test_fails_instead_of_hanging(tmp_path):
    (tmp_path / "test_hang.py").write_text("import time\n\ndef test_hang():\n    time.sleep(60)\n")
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:dash", "-o", "timeout=2", "-p", "no:cacheprovider",
                           str(tmp_path / "test_hang.py")], capture_output=True, text=True, timeout=50)  # fmt: skip
    assert proc.returncode == 1 and "Timeout" in proc.stdout, proc.stdout[-2000:]
