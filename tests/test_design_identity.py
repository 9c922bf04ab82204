"""One digest per design (aerobat.design.digest): every writer records it, the pipeline's keys
keep it, and files written with the legacy digest (gain files, run folders) are still read."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from aerobat.cli import app
from aerobat.design import DesignError, digest, digest_matches, legacy_digest, load_design
from aerobat.design.settings import Settings
from aerobat.gains import AttitudeGains, design_sha256, load_gains
from aerobat.optimize import gait_problem
from aerobat.sim import design_digest
from aerobat.stages import digest as canonical_digest

KC = (0.42, -0.26, -0.38, -0.097)
runner = CliRunner()


def test_every_writer_records_the_one_digest():
    design = load_design("mimic")
    d = digest(design)
    assert len(d) == 64 and d == digest(load_design("mimic"))
    assert d == design_digest(design) == design_sha256(design)
    assert AttitudeGains.from_pitch(design, KC, 33.0).design_sha256 == d
    assert gait_problem("mimic", Settings()).definition()["design_sha256"] == d
    assert digest(load_design("ks7")) != d


def test_the_digest_is_the_pipelines_so_its_results_folders_keep_their_keys():
    for name in ("mimic", "ks7"):
        design = load_design(name)
        assert digest(design) == canonical_digest(design.model_dump(mode="json"))


def test_the_legacy_digest_is_recognised_and_nothing_else():
    design = load_design("mimic")
    assert legacy_digest(design) != digest(design)
    assert digest_matches(digest(design), design) and digest_matches(legacy_digest(design), design)
    assert not digest_matches("0" * 64, design)
    assert not digest_matches(legacy_digest(load_design("ks7")), design)


def test_a_gain_file_with_the_legacy_digest_is_still_read(tmp_path):
    design = load_design("mimic")
    path = AttitudeGains.from_pitch(design, KC, 33.0).save(tmp_path / "g.json")
    raw = json.loads(path.read_text())
    raw["design_sha256"] = legacy_digest(design)  # as written before aerobat.design.digest
    path.write_text(json.dumps(raw))
    back = load_gains(path, design)
    assert back.design_sha256 == digest(design)  # read as the current digest
    assert json.loads(back.save(tmp_path / "again.json").read_text())["design_sha256"] == (
        digest(design)
    )
    raw["design_sha256"] = legacy_digest(load_design("ks7"))  # another design's: refused
    path.write_text(json.dumps(raw))
    with pytest.raises(DesignError, match="'design_sha256' does not match design mimic"):
        load_gains(path, design)


def test_an_optimize_run_folder_with_the_legacy_digest_still_resumes(tmp_path):
    cfg = tmp_path / "short.toml"
    cfg.write_text("[sim]\nt_end_s = 0.02\n")
    out = tmp_path / "gait"
    args = ["optimize", "gait", "-d", "mimic", "--config", str(cfg), "--workers", "1"]
    made = runner.invoke(app, [*args, "--budget", "8", "--out", str(out)])
    assert made.exit_code == 0, made.output
    run = json.loads((out / "run.json").read_text())
    design = load_design("mimic")
    assert run["problem"]["design_sha256"] == digest(design)
    run["problem"]["design_sha256"] = legacy_digest(design)  # a folder written before
    (out / "run.json").write_text(json.dumps(run))
    resumed = runner.invoke(app, [*args, "--budget", "16", "--out", str(out), "--resume"])
    assert resumed.exit_code == 0, resumed.output
    assert json.loads((out / "run.json").read_text())["problem"]["design_sha256"] == (
        digest(design)
    )
    # the gait result of a legacy run folder is still one of mimic (optimize pitch --gait)
    from aerobat.cli.optimize import read_gait_result

    (out / "run.json").write_text(json.dumps(run))
    params, _ = read_gait_result(out / "result.json", design)
    assert sorted(params) == sorted(design.fdcs)
    # another design's digest is still another run
    run["problem"]["design_sha256"] = legacy_digest(load_design("ks7"))
    (out / "run.json").write_text(json.dumps(run))
    refused = runner.invoke(app, [*args, "--budget", "16", "--out", str(out), "--resume"])
    assert refused.exit_code != 0 and "its design" in refused.stderr
