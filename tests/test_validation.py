"""The quick form of every validation entry runs and writes its PNG, CSV and JSON.

The verdicts themselves are findings, not test outcomes: a claim the model
does not reproduce is reported in docs/validation.md, not hidden by a test.
"""

import json

import pytest

from validation.__main__ import main
from validation.common import REGISTRY


@pytest.mark.slow
def test_quick_forms_write_outputs(tmp_path):
    assert main(["run", "--form", "quick", "--out", str(tmp_path), "--jobs", "2"]) == 0
    for name in REGISTRY:
        out = tmp_path / "quick"
        assert (out / f"{name}.png").stat().st_size > 1000
        assert (out / f"{name}.csv").stat().st_size > 0
        rec = json.loads((out / f"{name}.json").read_text())
        assert rec["version"] and rec["root_seed"] and rec["claims"]
        for c in rec["claims"]:
            assert c["verdict"] in ("reproduced", "partly reproduced", "not reproduced")
    # a rerun finds every point in the cache and runs nothing
    assert main(["run", "fig1", "--form", "quick", "--out", str(tmp_path)]) == 0


def test_unknown_entry_is_an_error(tmp_path, capsys):
    assert main(["run", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown entry" in capsys.readouterr().err
