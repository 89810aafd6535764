"""docs/guide-rig.md: every bash command runs as written (in a fresh folder with the
repository's calibration/), and what the guide says about its results holds."""

from __future__ import annotations

import json

from tests.test_demo_docs import ROOT, commands, run, workdir  # noqa: F401  (fixture)


def test_guide_rig(workdir, monkeypatch):  # noqa: F811
    cmds = commands((ROOT / "docs" / "guide-rig.md").read_text(encoding="utf-8"))
    assert len(cmds) == 6
    for c in cmds:
        run(c, workdir, monkeypatch)
    lot1 = workdir / "lot-RIG-001"
    assert sorted(p.name for p in lot1.glob("*.h5")) == [f"S{s}_{n}.h5" for s in (1, 2, 3)
                                                        for n in (1, 2, 3)]
    assert json.loads((workdir / "reports" / "RIG-001.json").read_text())["verdict"] == "pass"
    # interactive: the first shot set aside, the note kept with the repeat
    lot2 = workdir / "lot-RIG-002"
    assert (lot2 / "excluded" / "S1_1.h5").is_file()
    assert sorted(p.name for p in lot2.glob("*.h5")) == ["S1_2.h5"]
    state = json.loads((lot2 / "rig-session.json").read_text())
    assert state["attempts"][1]["notes"] == ["chipped corner"]
    # rehearsal: three faults, each a REPEAT record, the session ran to the lot record
    recs = [json.loads(x) for x in (workdir / "lot-RIG-003.jsonl").read_text().splitlines()]
    assert [r["verdict"] for r in recs if r["type"] == "shot"].count("REPEAT") == 3
    assert recs[-1]["type"] == "lot"
    assert sorted(p.name for p in (workdir / "lot-RIG-003" / "excluded").glob("*.h5")) == [
        "S1_2.h5", "S2_3.h5"]
