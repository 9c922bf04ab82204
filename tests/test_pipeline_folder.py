"""The results folder as a contract (issue 28 items 1–3): what `pipeline --force` and
`--resume` may touch, checked on `aerobat.pipeline.prepare_folder` before any work (no flight)."""

from __future__ import annotations

import json

import pytest

from aerobat.io import OutputPathError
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


@pytest.mark.parametrize("kind", ["symlink", "hard link", "fifo", "folder as file"])
def test_a_file_the_run_writes_that_is_not_a_regular_file_of_its_own_is_refused_first(
    tmp_path, kind
):
    """The probe's cases 2, 3, 4, 8, 9: a result replaced by a link out of the folder, a hard
    link, a FIFO, a stage folder replaced by a file — each refused before anything is removed
    or written (the run used to read through, append through, or half clear the folder)."""
    import os

    m = made(tmp_path)
    victim = tmp_path.parent / f"victim-{kind.replace(' ', '-')}"
    victim.write_text("the victim's")
    target = tmp_path / "gait" / "run.json"
    target.unlink()
    if kind == "symlink":
        target.symlink_to(victim)
    elif kind == "hard link":
        os.link(victim, target)
    elif kind == "fifo":
        os.mkfifo(target)
    else:
        (tmp_path / "gait.json").unlink()
        m.files.pop("gait.json")
        m.save()
        (tmp_path / "gait" / "run.json").parent.rename(tmp_path / "old_gait")
        (tmp_path / "gait").write_text("a user's note where the stage folder was")
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    for resume, force in ((True, False), (False, True)):
        with pytest.raises((PipelineInputError, OutputPathError)):
            prepare_folder(tmp_path, PLANNED, resume=resume, force=force, design=ONELOOP)
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before
    assert victim.read_text() == "the victim's"


def test_force_keeps_a_file_edited_after_the_pipeline_wrote_it_and_says_so(tmp_path):
    """The probe: an appended report.md was deleted by --force in silence."""
    made(tmp_path)
    (tmp_path / "gait.json").write_text("the pipeline's gait.json, and my notes")
    with pytest.raises(PipelineInputError, match=r"gait\.json changed since the pipeline wrote it"):
        prepare_folder(tmp_path, PLANNED, force=True, design=ONELOOP)
    assert (tmp_path / "gait.json").read_text().endswith("my notes")
    assert (tmp_path / "gait" / "run.json").exists()


def test_resume_of_a_manifest_whose_design_was_removed_is_refused(tmp_path):
    m = made(tmp_path)
    m.design = None
    m.save()
    with pytest.raises(PipelineInputError, match="records no design"):
        prepare_folder(tmp_path, PLANNED, resume=True, design=ONELOOP)


def test_a_users_file_in_a_folder_without_results_is_named_as_theirs_not_as_results(tmp_path):
    """The probe: a user's own report.md with no manifest was called results to --resume or
    --force, both of which then refused."""
    (tmp_path / "report.md").write_text("my report")
    for resume, force in ((False, False), (True, False), (False, True)):
        with pytest.raises(PipelineInputError, match=r"report\.md, which the run would write"):
            prepare_folder(tmp_path, PLANNED, resume=resume, force=force, design=ONELOOP)
    assert (tmp_path / "report.md").read_text() == "my report"
