"""scripts/build_table.py: the table it writes from its rows (the flights themselves are the
real-firmware tests' business)."""

from __future__ import annotations

from pathlib import Path

from scripts import build_table as bt

ROWS = [
    {"firmware": "PX4 quad", "plant": "workshop build", "controller": "annb_stiff", "outcome": "landed and disarmed",
     "x_mm": 6.7, "y_mm": 5.8},
    {"firmware": "PX4 quad", "plant": "workshop build", "controller": "pid", "outcome": "landed and disarmed",
     "x_mm": 100.2, "y_mm": 106.6},
    {"firmware": "PX4 quad", "plant": "heavy build", "controller": "annb_stiff",
     "outcome": "mission aborted (step 2 (hover, line 8): position error 1.503 m > 1.5 m); landed and disarmed",
     "x_mm": 730.8, "y_mm": 668.9},
    {"firmware": "PX4 quad", "plant": "heavy build", "controller": "pid", "error": "no result: boom"},
]


def test_one_line_per_firmware_and_plant_one_column_per_controller_flown():
    lines = bt.table(ROWS).splitlines()
    assert lines[0] == "| firmware | plant | annb_stiff X / Y (mm) | pid X / Y (mm) |"
    assert lines[2] == "| PX4 quad | workshop build | 6.7 / 5.8 | 100.2 / 106.6 |"
    assert lines[3] == "| PX4 quad | heavy build | 730.8 / 668.9 (aborted in hover) | no result: boom |"
    assert len(lines) == 4


def test_the_readme_gets_only_the_rows_a_test_guards(tmp_path: Path, monkeypatch):
    doc, readme = tmp_path / "builds.md", tmp_path / "README.md"
    for p in (doc, readme):
        p.write_text(f"before\n{bt.BEGIN}\nold\n{bt.END}\nafter\n")
    monkeypatch.setattr(bt, "DOC", doc)
    monkeypatch.setattr(bt, "README", readme)
    bt.write_docs(ROWS, bt.ROOT / "configs/missions/paper_sim_short.yaml")
    r = readme.read_text()
    assert "| PX4 quad | workshop build | annb_stiff | 6.7 / 5.8 | landed and disarmed |" in r
    assert "100.2" not in r and "heavy" not in r and "old" not in r
    assert r.startswith("before\n") and r.endswith("after\n")
    d = doc.read_text()
    assert "configs/missions/paper_sim_short.yaml" in d and "100.2 / 106.6" in d and "heavy build" in d


def test_a_kept_row_is_taken_only_for_its_own_mission(tmp_path: Path):
    import json
    mission = bt.ROOT / "configs/missions/paper_sim_short.yaml"
    kept = tmp_path / "px4_quad_workshop_build_annb_stiff.row.json"
    kept.write_text(json.dumps({"mission": str(mission), "row": ROWS[0]}))
    assert bt._kept_row(kept, mission) == ROWS[0]
    assert bt._kept_row(kept, bt.MISSION) is None  # flown on another mission: flown again
    kept.write_text("{not json")
    assert bt._kept_row(kept, mission) is None
    assert bt._kept_row(tmp_path / "absent.row.json", mission) is None


def test_a_guarded_row_flown_three_times_gives_its_worst_x_and_y():
    a, b, c = ({**ROWS[0], "x_mm": x, "y_mm": y} for x, y in ((4.3, 1.4), (3.5, 2.9), (3.8, 3.2)))
    r = bt.worst_of([a, b, c])
    assert (r["x_mm"], r["y_mm"]) == (4.3, 3.2) and r["flights"] == [[4.3, 1.4], [3.5, 2.9], [3.8, 3.2]]
    assert "(worst of 3)" in bt.table([r]) and "4.3 / 3.2 (worst of 3)" in bt.readme_table([r])
    assert bt.worst_of([a]) is a
    assert bt.worst_of([a, ROWS[3], c]) is ROWS[3]  # a flight with no result stands for the row
    aborted = {**b, "outcome": "mission aborted (step 2 (hover, line 8): x); landed and disarmed"}
    assert bt.worst_of([a, aborted, c]) is aborted
