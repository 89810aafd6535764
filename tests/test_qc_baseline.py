"""Control charts by the amount of data: 1 lot (no limits), 5 lots (provisional limits),
25 lots (a frozen Phase I baseline in the register, later lots judged against it); the
``labqc qc baseline`` command; the chart page says which."""

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from labqc.cli import app
from labqc.errors import LabqcError
from labqc.qc import parse_spec, read_register, run_qc
from labqc.qc.register import (
    MIN_BASELINE_LOTS,
    auto_baseline,
    control_from_register,
    freeze_baseline,
    read_baselines,
    write_register,
)
from labqc.qc.spc import xbar_r_chart
from labqc.qc.synthetic import write_synthetic_lot

SPEC = parse_spec("[product]\nname = 'x'\ncode = 'BSL'\n[conditions]\nR_m = 0.025\n"
                  "M_kg = 6.28\nV_min_m_s = 0.2\nV_max_m_s = 0.4\nthickness_m = inf\n"
                  "[sampling]\nspecimens = 1\nimpacts_per_specimen = 1\n"
                  "[measured]\nu_max = { min = 1e-3, max = 1e-2 }\n")
MU, SD = 5.2e-3, 0.05e-3


def _entries(n, shift_from=None, shift=0.0, seed=1, product="BSL"):
    """n lots of 3 specimen values of u_max ~ N(MU, SD); lots from ``shift_from`` on moved."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        v = rng.normal(MU, SD, 3) + (shift if shift_from is not None and k >= shift_from else 0)
        out.append({"format": "labqc-lot-register", "version": 1, "product": product,
                    "lot": f"L{k + 1:02d}", "values": {"u_max": [float(x) for x in v]},
                    "traces": []})
    return out


def test_one_lot_has_no_limits_and_says_why():
    c = control_from_register(_entries(1), SPEC)["u_max"]
    assert c["status"] == "none"
    assert c["message"] == "insufficient data: 1 lot, limits need >= 20 (or a frozen baseline)"
    ch = c["chart"]
    assert not ch.has_limits and np.all(np.isnan(ch.ucl)) and ch.out_of_control == ()
    assert c["capability"]["cpk"] is None and "insufficient data" in c["capability"]["reason"]


def test_five_lots_give_provisional_limits_from_themselves():
    e = _entries(5)
    c = control_from_register(e, SPEC)["u_max"]
    assert c["status"] == "provisional" and "provisional limits from 5 lots" in c["message"]
    own = xbar_r_chart([x["values"]["u_max"] for x in e])
    assert c["chart"].center == pytest.approx(own.center, rel=1e-15)
    assert c["chart"].sigma == pytest.approx(own.sigma, rel=1e-15) and not c["chart"].frozen
    # 15 values < 30: the minimum-data rule withholds Cpk
    assert c["capability"]["cpk"] is None and "15 observation(s)" in c["capability"]["reason"]
    assert auto_baseline(e) is None, "no automatic baseline before 20 lots"


def test_twenty_five_lots_are_judged_against_the_frozen_first_twenty():
    # lots 21-25 shifted by 4 within-lot sigmas: against their own limits they would pull the
    # centre and widen the limits; against the frozen baseline they are out of control
    e = _entries(25, shift_from=20, shift=4 * SD)
    base = auto_baseline(e)
    assert base["lots"] == [f"L{k:02d}" for k in range(1, MIN_BASELINE_LOTS + 1)]
    q = base["quantities"]["u_max"]
    first20 = xbar_r_chart([x["values"]["u_max"] for x in e[:20]])
    assert q["center"] == pytest.approx(first20.center, rel=1e-15)
    assert q["sigma"] == pytest.approx(first20.sigma, rel=1e-15)
    assert q["n_obs"] == 60 and q["n_lots"] == 20 and q["kind"] == "xbar-r"
    c = control_from_register(e, SPEC, baseline=base)["u_max"]
    ch = c["chart"]
    assert c["status"] == "frozen" and ch.frozen
    assert c["message"].startswith("frozen baseline from lots L01–L20 (20 lots")
    assert np.allclose(ch.ucl, q["center"] + 3 * q["sigma"] / math.sqrt(3), rtol=0, atol=0)
    late = set(range(20, 25))
    assert late <= set(ch.out_of_control), ch.out_of_control
    assert all("WE1" in ch.flags[k] for k in late)
    # limits from all 25 lots would have moved with the shifted lots: centre pulled up by
    # ~5/25 of the shift (0.8 sigma), which the frozen baseline is not
    own = xbar_r_chart([x["values"]["u_max"] for x in e])
    assert own.center - q["center"] > 0.5 * SD and ch.center == q["center"]
    # capability from the baseline: 60 values, with intervals
    cap = c["capability"]
    assert cap["n_obs"] == 60 and cap["cpk"] is not None and cap["cpk_ci"][0] < cap["cpk"]
    assert cap["cpk"] == pytest.approx(min(1e-2 - q["center"], q["center"] - 1e-3)
                                       / (3 * q["sigma"]), rel=1e-12)


def test_run_qc_freezes_the_baseline_at_twenty_lots_and_keeps_it(tmp_path):
    reg = tmp_path / "register-BSL.jsonl"
    write_register(reg, _entries(19), {})
    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}},
                        velocities=(0.285,), lot_id="NEW")
    res = run_qc(lot, SPEC, out=tmp_path / "r.pdf", register=reg, pdf=False, workers=1)
    assert res.verdict == "pass", res.reasons
    c = res.control["u_max"]
    assert c["status"] == "frozen" and c["baseline"]["lots"][-1] == "NEW"
    stored = read_baselines(reg)["BSL"]
    assert stored["lots"] == c["baseline"]["lots"] and len(stored["lots"]) == 20
    assert [e["lot"] for e in read_register(reg)][-1] == "NEW", "baselines are not lots"
    from labqc.qc.console import qc_text

    assert "control    frozen baseline from lots L01–NEW (20 lots" in qc_text(res)
    summary = res.summary()["control"]["u_max"]
    assert summary["status"] == "frozen" and summary["chart"]["frozen"] is True
    # a later lot keeps the same baseline (not re-frozen from the first 20 of 21)
    lot2 = tmp_path / "lot2"  # its own impact: the same traces again would be duplicates
    write_synthetic_lot(lot2, {"S1": {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}},
                        velocities=(0.285,), lot_id="NEW2", seed=7)
    res2 = run_qc(lot2, SPEC, out=tmp_path / "r.pdf", register=reg, pdf=False, workers=1)
    assert res2.verdict == "pass", res2.reasons
    assert read_baselines(reg)["BSL"] == stored
    assert res2.control["u_max"]["chart"].labels[-1] == "NEW2"
    assert res2.control["u_max"]["chart"].center == stored["quantities"]["u_max"]["center"]


def test_baseline_command(tmp_path):
    reg = tmp_path / "register.jsonl"
    write_register(reg, _entries(6) + _entries(2, product="OTHER"), {})
    runner = CliRunner()
    r = runner.invoke(app, ["qc", "baseline", str(reg), "--lots", "L02..L05",
                            "--product", "BSL"])
    assert r.exit_code == 0, r.output
    assert "frozen baseline from lots L02–L05 (4 lots" in r.output
    base = read_baselines(reg)["BSL"]
    assert base["lots"] == ["L02", "L03", "L04", "L05"]
    assert base["source"] == "labqc qc baseline (--lots L02..L05)"
    assert len(read_register(reg)) == 8, "the lots are kept"
    r = runner.invoke(app, ["qc", "baseline", str(reg), "--first", "3", "--product", "BSL",
                            "--json"])
    assert r.exit_code == 0 and json.loads(r.output)["lots"] == ["L01", "L02", "L03"]
    # the central -v/-q options reach this sub-command too (it is its own Typer app)
    for flag in ("-q", "-vv"):
        r = runner.invoke(app, ["qc", "baseline", str(reg), "--first", "3", "--product", "BSL",
                                flag])
        assert r.exit_code == 0 and "frozen baseline from lots L01–L03" in r.stdout, r.output
    assert read_baselines(reg)["BSL"]["lots"] == ["L01", "L02", "L03"], "replaced"
    for args, msg in ((["--product", "BSL", "--lots", "L02..L99"], "lot 'L99' is not in"),
                      (["--product", "BSL", "--lots", "L04..L02"], "comes before"),
                      (["--product", "BSL", "--first", "7"], "holds 6 lot(s)"),
                      (["--product", "BSL", "--lots", "L01"], "at least 2 lots"),
                      ([], "holds lots of 2 products"),
                      (["--product", "BSL", "--first", "2", "--lots", "L01..L02"], "not both")):
        r = runner.invoke(app, ["qc", "baseline", str(reg), *args])
        assert r.exit_code == 1 and msg in r.output, (args, r.output)
    with pytest.raises(LabqcError, match="does not exist"):
        freeze_baseline(tmp_path / "none.jsonl")
    # an older labqc (register version 1) stops on the baseline line with a clear message
    line = [x for x in reg.read_text().splitlines() if '"baseline"' in x][0]
    assert json.loads(line)["version"] == 2


@pytest.mark.parametrize("n_before, words", [
    (0, "insufficient data: 1 lot, limits need >= 20 (or a frozen baseline)"),
    (4, "u_max [mm]: Xbar-R chart, 5 lots; PROVISIONAL limits"),
    (24, "u_max [mm]: Xbar-R chart, 25 lots; frozen baseline from lots L01–L20 (20 lots"),
])
def test_chart_page_says_what_its_limits_are(tmp_path, n_before, words):
    """The control-chart page of a lot with 0, 4 and 24 lots before it: the status in words,
    limit labels beside the plot (not on it), none overlapping another."""
    from labqc.report.control import control_pages
    from labqc.report.layout import Document

    reg = tmp_path / "register.jsonl"
    write_register(reg, _entries(n_before, shift_from=20, shift=4 * SD), {})
    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76},
                              "S2": {"E_inf": 160e3, "gamma": 0.97, "tau": 0.76}},
                        velocities=(0.285,), lot_id="NEW")
    spec = parse_spec(str(SPEC.text).replace("specimens = 1", "specimens = 2"))
    r = run_qc(lot, spec, out=tmp_path / "r.pdf", register=reg, pdf=False, workers=1)
    doc = Document("h", "f")
    control_pages(doc, r)
    assert len(doc.pages) == 1, "one page for one quantity"
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = doc.pages[0]
    FigureCanvasAgg(fig).draw()
    texts = [t.get_text() for t in fig.texts]
    assert any(words in t for t in texts), texts
    axes = fig.axes
    if n_before == 0:
        assert axes == [], "no empty chart for a single lot"
        return
    ren = fig.canvas.get_renderer()
    for ax in axes:
        right = ax.get_window_extent(ren).x1
        labels = [c for c in ax.texts if c.get_text().split()[0] in ("UCL", "CL", "LCL",
                                                                      "spec")]
        assert labels, "limit values are labelled"
        boxes = [c.get_window_extent(ren) for c in labels]
        assert all(b.x0 >= right for b in boxes), "labels beside the axes, not on the plot"
        for a in range(len(boxes)):
            for b in range(a + 1, len(boxes)):
                assert not boxes[a].overlaps(boxes[b]), (labels[a].get_text(),
                                                         labels[b].get_text())
        lo, hi = ax.get_ylim()
        ucl = [float(c.get_text().split()[-1]) for c in labels if c.get_text().startswith(
            "UCL")][0]
        assert lo < ucl < hi, "the limit is inside the view, not on its edge"
