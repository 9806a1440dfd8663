"""``hrc-ompl bench kernels --json`` prints one JSON object with the promised keys (tiny sizes)."""

from __future__ import annotations

import json

from hrc_ompl.cli.main import main


def test_bench_kernels_json(capsys):
    argv = ["bench", "kernels", "--json", "--batch", "64", "--repeats", "1"]
    argv += ["--fcl-configs", "4", "--segseg-rows", "14", "--segseg-cols", "5", "--no-torch"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("fk_configs_per_s", "segseg_pairs_per_s", "fcl_checks_per_s"):
        assert out[key] > 0, key
    assert out["batch"] == 64
    assert out["statistic"] == "median"


def test_bench_kernels_text(capsys):
    argv = ["bench", "kernels", "--batch", "32", "--repeats", "1", "--fcl-configs", "2"]
    argv += ["--segseg-rows", "7", "--segseg-cols", "3", "--no-torch"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "FK link poses" in text
    assert "configs/s" in text
