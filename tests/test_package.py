"""The top-level package: its curated public API, and an import that stays light."""

import subprocess
import sys

import formationlab


def test_public_api_is_curated():
    assert sorted(formationlab.__all__) == sorted(set(formationlab.__all__))
    for name in formationlab.__all__:
        assert hasattr(formationlab, name), name


def test_import_does_not_pull_matplotlib():
    code = "import sys, formationlab; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
