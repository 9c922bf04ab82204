"""aerobat.stages: content keys, reuse by key, the manifest and what --force removes — on toy
stages that count their calls (no physics)."""

from __future__ import annotations

import hashlib
import json

import pytest

from aerobat.stages import (
    MANIFEST,
    Manifest,
    ManifestError,
    PipelineInterrupted,
    Stage,
    check_graph,
    clear_manifest,
    run_stages,
    stage_keys,
)

DESIGN = "d" * 64


class Toy:
    """A three-stage chain a -> b -> c and a side stage s, each counting its computations."""

    def __init__(self, depends_b=None):
        self.calls: list[str] = []
        self.depends_b = depends_b or {"budget": 1}

    def stages(self) -> list[Stage]:
        def a(inp):
            self.calls.append("a")
            inp.path("a.txt").write_text("made by a")
            return {"x": 2}

        def b(inp):
            self.calls.append("b")
            return {"y": inp.result("a")["x"] * 10, "a_files": [f.name for f in inp.files("a")]}

        def c(inp):
            self.calls.append("c")
            inp.path("out/c.txt").parent.mkdir(exist_ok=True)
            inp.path("out/c.txt").write_text(str(inp.result("b")["y"]))
            return {"z": inp.result("b")["y"] + 1}

        def s(inp):
            self.calls.append("s")
            return {"side": True}

        return [
            Stage("a", (), a, {"settings": "A"}, ("a.txt",)),
            Stage("s", (), s, {"settings": "A"}),
            Stage("b", ("a",), b, self.depends_b),
            Stage("c", ("b",), c, {}, ("out/c.txt",), "the last stage"),
        ]


def run(out, toy, resume=False, **kw):
    return run_stages(toy.stages(), out, DESIGN, resume=resume, log=lambda m: None, **kw)


def test_a_key_changes_with_its_inputs_and_with_the_keys_upstream_only():
    base = stage_keys(Toy().stages(), DESIGN)
    changed = stage_keys(Toy({"budget": 2}).stages(), DESIGN)
    assert {n for n in base if base[n] != changed[n]} == {"b", "c"}
    other_design = stage_keys(Toy().stages(), "e" * 64)
    assert all(other_design[n] != base[n] for n in base)
    assert stage_keys(Toy().stages(), DESIGN) == base  # deterministic


def test_a_fresh_run_computes_every_stage_and_stores_its_key_beside_its_result(tmp_path):
    toy = Toy()
    done = run(tmp_path, toy)
    assert toy.calls == ["a", "s", "b", "c"]
    assert {o.status for o in done.values()} == {"computed"}
    keys = stage_keys(toy.stages(), DESIGN)
    record = json.loads((tmp_path / "c.json").read_text())
    assert record["key"] == keys["c"] and record["reads"] == {"b": keys["b"]}
    assert record["result"] == {"z": 21} and record["files"] == ["out/c.txt"]
    assert done["b"].result["a_files"] == ["a.txt"]  # what a stage reads of another's files


def test_resume_reuses_every_stage_whose_key_matches(tmp_path):
    run(tmp_path, Toy())
    toy = Toy()
    done = run(tmp_path, toy, resume=True)
    assert toy.calls == []
    assert {o.status for o in done.values()} == {"reused"}
    assert done["c"].result == {"z": 21}
    assert done["c"].summary()["status"] == "reused" and done["c"].summary()["reads"] == ["b"]


def test_resume_recomputes_a_changed_stage_and_every_stage_downstream(tmp_path):
    run(tmp_path, Toy())
    toy = Toy({"budget": 2})
    done = run(tmp_path, toy, resume=True)
    assert toy.calls == ["b", "c"]
    assert {n: o.status for n, o in done.items()} == {
        "a": "reused",
        "s": "reused",
        "b": "computed",
        "c": "computed",
    }


def test_a_stage_whose_file_is_gone_or_record_damaged_is_computed_again(tmp_path):
    run(tmp_path, Toy())
    (tmp_path / "out" / "c.txt").unlink()
    (tmp_path / "s.json").write_text("{not json")
    toy = Toy()
    run(tmp_path, toy, resume=True)
    assert toy.calls == ["s", "c"]


def test_without_resume_every_stage_is_computed(tmp_path):
    run(tmp_path, Toy())
    toy = Toy()
    run(tmp_path, toy)
    assert toy.calls == ["a", "s", "b", "c"]


def test_a_stop_request_ends_the_run_before_the_next_stage_with_the_finished_ones_saved(
    tmp_path,
):
    asked = []

    def stop():
        asked.append(1)
        return "interrupted by SIGTERM" if len(asked) > 2 else None

    with pytest.raises(PipelineInterrupted, match="SIGTERM"):
        run(tmp_path, Toy(), should_stop=stop)
    assert (tmp_path / "s.json").exists() and not (tmp_path / "b.json").exists()
    toy = Toy()
    run(tmp_path, toy, resume=True)
    assert toy.calls == ["b", "c"]


def test_the_graph_refuses_a_read_of_a_later_stage_and_a_name_used_twice():
    a, b = Toy().stages()[0], Toy().stages()[2]
    with pytest.raises(ValueError, match="not an earlier stage"):
        check_graph([b, a])
    with pytest.raises(ValueError, match="listed twice"):
        check_graph([a, a])
    with pytest.raises(ValueError, match="inside the output folder"):
        check_graph([Stage("x", (), lambda i: {}, files=("../escape.txt",))])


def test_the_manifest_lists_every_file_made_and_the_folders_created(tmp_path):
    run(tmp_path, Toy())
    m = Manifest.read(tmp_path)
    assert set(m.files) == {"a.json", "a.txt", "s.json", "b.json", "c.json", "out/c.txt"}
    assert m.folders == ["out"]


def test_force_removes_only_the_manifests_files_and_keeps_a_users_own(tmp_path):
    run(tmp_path, Toy())
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "out" / "notes").mkdir()
    (tmp_path / "out" / "notes" / "n.txt").write_text("mine too")
    (tmp_path / "z.json").write_text("a user's json, not the pipeline's")
    removed = clear_manifest(tmp_path)
    assert set(removed) == {"a.json", "a.txt", "s.json", "b.json", "c.json", "out/c.txt"}
    left = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    assert left == ["notes.txt", "out", "out/notes", "out/notes/n.txt", "z.json"]


def test_force_removes_a_folder_the_pipeline_made_once_it_is_empty(tmp_path):
    run(tmp_path, Toy())
    clear_manifest(tmp_path)
    assert not (tmp_path / "out").exists() and not (tmp_path / MANIFEST).exists()


@pytest.mark.parametrize(
    "body",
    [
        "{broken",
        json.dumps({"format_version": 1, "files": ["../../etc/passwd"], "folders": []}),
        json.dumps({"format_version": 1, "files": ["/etc/passwd"], "folders": []}),
        json.dumps({"format_version": 99, "files": [], "folders": []}),
    ],
)
def test_a_manifest_that_cannot_be_trusted_removes_nothing(tmp_path, body):
    run(tmp_path, Toy())
    (tmp_path / MANIFEST).write_text(body)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    with pytest.raises(ManifestError, match=r"manifest\.json"):
        clear_manifest(tmp_path)
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


# -- the folder contract (issue 28) ------------------------------------------------------------


def test_the_manifest_records_what_was_written_with_its_size_and_hash_and_not_what_was_not(
    tmp_path,
):
    def writes_one(inp):
        inp.path("made.txt").write_text("made")
        return {}

    run_stages([Stage("w", (), writes_one, {}, ("made.txt", "never.txt"))], tmp_path, DESIGN)
    m = Manifest.read(tmp_path)
    assert set(m.files) == {"w.json", "made.txt"}
    assert m.files["made.txt"] == {
        "bytes": 4,
        "sha256": hashlib.sha256(b"made").hexdigest(),
    }
    assert m.holds("made.txt") and m.holds("w.json") and not m.holds("never.txt")


def test_resume_recomputes_a_stage_whose_file_or_record_was_changed_after_it_was_written(
    tmp_path,
):
    run(tmp_path, Toy())
    (tmp_path / "a.txt").write_text("made by a, then cut")  # another size
    record = json.loads((tmp_path / "b.json").read_text())
    record["result"]["y"] = 999  # a number edited into a stage's record
    (tmp_path / "b.json").write_text(json.dumps(record))
    toy = Toy()
    done = run(tmp_path, toy, resume=True)
    assert toy.calls == ["a", "b"]  # c's key is b's key, not b's numbers: c is as it was
    assert done["b"].result["y"] == 20 and done["c"].status == "reused"


def test_force_never_removes_through_a_folder_that_is_a_link(tmp_path):
    out, victim = tmp_path / "out_dir", tmp_path / "victim"
    run(out, Toy())
    victim.mkdir()
    (victim / "c.txt").write_text("the victim's own")
    for p in (out / "out").iterdir():
        p.unlink()
    (out / "out").rmdir()
    (out / "out").symlink_to(victim)  # the stage folder now points out of the output folder
    removed = clear_manifest(out)
    assert "out/c.txt" not in removed
    assert (victim / "c.txt").read_text() == "the victim's own"


def test_an_older_aerobats_manifest_is_refused_before_anything_is_removed(tmp_path):
    run(tmp_path, Toy())
    (tmp_path / MANIFEST).write_text(
        json.dumps({"format_version": 1, "files": ["a.txt"], "folders": []})
    )
    with pytest.raises(ManifestError, match="older aerobat"):
        clear_manifest(tmp_path)
    assert (tmp_path / "a.txt").exists()


def test_a_stage_recomputed_because_its_file_changed_does_not_take_up_the_changed_file(tmp_path):
    """The probe's case 1: an edited gait/result.json was "recomputed" in 0 s by the
    optimiser's own resume, which read the edited value back, and reported with exit 0."""

    def resumable(inp):
        path = inp.path("r.txt")
        if inp.resume and path.is_file():  # as an optimiser continues from its own files
            return {"value": path.read_text()}
        path.write_text("computed")
        return {"value": "computed"}

    stages = [Stage("r", (), resumable, {}, ("r.txt",))]
    run_stages(stages, tmp_path, DESIGN)
    (tmp_path / "r.txt").write_text("edited")
    done = run_stages(stages, tmp_path, DESIGN, resume=True)
    assert done["r"].status == "computed" and done["r"].result == {"value": "computed"}


def test_a_file_a_stage_rewrites_is_pending_until_written_again(tmp_path):
    """The probe: after an interrupted stage the manifest kept the old hash of a file the
    stage was rewriting."""
    m = Manifest(tmp_path)
    m.plan(["a.txt"])
    (tmp_path / "a.txt").write_text("first")
    m.record(["a.txt"])
    m.pending(["a.txt"])
    assert Manifest.read(tmp_path).files["a.txt"] == {"pending": True}


def test_a_manifest_naming_a_file_no_file_system_takes_is_refused(tmp_path):
    (tmp_path / MANIFEST).write_text(
        json.dumps(
            {
                "format_version": 2,
                "design": None,
                "files": {"a" * 5000: {"pending": True}},
                "folders": [],
            }
        )
    )
    with pytest.raises(ManifestError, match="255 bytes"):
        clear_manifest(tmp_path)
