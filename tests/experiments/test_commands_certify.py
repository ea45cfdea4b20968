"""experiments/commands/certify.py: `softrigid certify` run as a user runs it: the bounds, the
verdict's exit status, the report and its record."""

from __future__ import annotations

import json
import math
import subprocess

import pytest
from run_record_checks import assert_describes_this_install


def test_certify_refuses_an_existing_report_and_replaces_it_with_force(tmp_path):
    report = tmp_path / "r.json"
    report.write_text("{}")
    argv = ["softrigid", "certify", "softrigid/Testbed-v0", "--samples", "50", "--out", str(report)]
    refused = subprocess.run(argv, capture_output=True, text=True)
    assert refused.returncode == 2 and "r.json already exists" in refused.stderr
    assert "gamma_1" not in refused.stdout and report.read_text() == "{}"
    forced = subprocess.run([*argv, "--force"], capture_output=True, text=True)
    assert forced.returncode == 1, forced.stderr  # written; the default gains fail the check
    assert json.loads(report.read_text())["samples"] >= 50  # the report replaced the old one
    assert (tmp_path / "r.run.yml").is_file()


def test_certify_prints_bounds_and_verdict(tmp_path):
    out = subprocess.run(
        [
            "softrigid",
            "certify",
            "softrigid/Testbed-v0",
            "--kp",
            "0.5",
            "--kd",
            "0.02",
            "--samples",
            "2000",
            "--out",
            str(tmp_path / "r.json"),
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 1, out.stderr  # a check that ran and failed
    assert "gamma_1 > (eq. gamma)" in out.stdout
    assert "NOT SATISFIED" in out.stdout and "sufficient, not necessary" in out.stdout
    assert (tmp_path / "r.json").exists()

    import json

    from softrigid.experiments.run_record import read_run_record

    record = read_run_record(tmp_path / "r.json")  # found beside it: r.run.yml
    assert (tmp_path / "r.run.yml").is_file()
    assert record["command"] == "certify"
    assert record["argv"][:3] == ["softrigid", "certify", "softrigid/Testbed-v0"]
    assert record["env_id"] == "softrigid/Testbed-v0" and record["env_kwargs"] == {}
    assert record["gains"] == {"K_P": 0.5, "K_D": 0.02}
    assert record["seed"] == 0 and record["seeds"] == []
    assert record["args"]["samples"] == 2000 and record["args"]["q_range"] == pytest.approx(math.pi)
    assert record["outputs"] == ["r.json"]
    assert json.loads((tmp_path / "r.json").read_text())["samples"] > 0
    assert_describes_this_install(record)


def test_certify_records_default_gains_and_env_kwargs(tmp_path):
    """Only --kd given: K_P is the env's default from config/gains.yml."""
    from softrigid.experiments.cli import main
    from softrigid.experiments.run_record import read_run_record

    out = tmp_path / "cert" / "finger.json"
    argv = ["certify", "softrigid/Finger-v0", "--kd", "0.7", "--samples", "200"]
    argv += ["--env-kwargs", "coupling=distance", "--out", str(out)]
    assert main(argv) == 1  # NOT SATISFIED: a failed check, the report still written
    record = read_run_record(tmp_path / "cert" / "finger.run.yml")
    assert record["argv"] == ["softrigid", *argv]
    assert record["gains"] == {"K_P": 1.0, "K_D": 0.7}
    assert record["env_kwargs"] == {"coupling": "distance"}
