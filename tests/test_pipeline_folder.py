"""The results folder as a contract (issue 28 items 1–3): what `pipeline --force` and
`--resume` may touch, checked on `aerobat.pipeline.prepare_folder` before any work (no flight)."""

from __future__ import annotations

import json

import pytest

from aerobat.pipeline import PipelineInputError, prepare_folder
from aerobat.stages import MANIFEST, Manifest

PLANNED = ["gait.json", "gait/run.json", "gait/result.json", "attitude_gain.json"]
ONELOOP = {"name": "oneloop", "digest": "a" * 64}


def made(out, design=ONELOOP, files=("gait.json", "gait/run.json")):
    """A folder as a run of ``design`` left it: its files written and recorded."""
    m = Manifest(out, design=design)
    m.plan(files)
    for f in files:
        (out / f).parent.mkdir(parents=True, exist_ok=True)
        (out / f).write_text(f"the pipeline's {f}")
    m.record(files)
    return m


def test_force_keeps_a_users_file_of_a_name_the_pipeline_writes_and_refuses_to_replace_it(
    tmp_path,
):
    """Item 2: a quick run's --force deleted the user's own attitude_gain.json, which the
    manifest listed because the pipeline might have written it."""
    made(tmp_path)
    (tmp_path / "attitude_gain.json").write_text("the user's own gain")
    with pytest.raises(PipelineInputError, match=r"attitude_gain\.json.*did not make"):
        prepare_folder(tmp_path, PLANNED, force=True, design=ONELOOP)
    assert (tmp_path / "attitude_gain.json").read_text() == "the user's own gain"
    assert (tmp_path / "gait.json").exists()  # nothing removed before the refusal


def test_a_stage_folder_that_is_a_link_out_of_the_folder_is_refused_before_anything(tmp_path):
    """Item 1: with OUT/gait a link to ../victim, --force replaced the victim's files."""
    out, victim = tmp_path / "out", tmp_path / "victim"
    out.mkdir()
    victim.mkdir()
    (victim / "run.json").write_text("the victim's")
    (out / "gait").symlink_to(victim)
    for resume, force in ((False, False), (True, False), (False, True)):
        with pytest.raises(PipelineInputError, match="is a link"):
            prepare_folder(out, PLANNED, resume=resume, force=force, design=ONELOOP)
    assert (victim / "run.json").read_text() == "the victim's"


def test_resume_refuses_a_folder_made_with_another_design_naming_both(tmp_path):
    """Item 3: a refit with the same name silently recomputed the whole run."""
    made(tmp_path)
    refit = {"name": "oneloop", "digest": "b" * 64}
    with pytest.raises(
        PipelineInputError, match=r"design oneloop \(digest aaaaaaaaaaaa\).*--force"
    ):
        prepare_folder(tmp_path, PLANNED, resume=True, design=refit)
    assert prepare_folder(tmp_path, PLANNED, resume=True, design=ONELOOP).design == ONELOOP


def test_force_removes_the_runs_files_and_records_the_new_design(tmp_path):
    made(tmp_path)
    (tmp_path / "notes.txt").write_text("mine")
    m = prepare_folder(tmp_path, PLANNED, force=True, design={"name": "x", "digest": "c" * 64})
    assert not (tmp_path / "gait.json").exists() and not (tmp_path / "gait").exists()
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert m.design["name"] == "x" and json.loads((tmp_path / MANIFEST).read_text())["files"] == {}
