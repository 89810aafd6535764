"""labqc qc --strict: the exit status says the verdict (0 PASS, 3 FAIL, 4 INCOMPLETE)."""

from typer.testing import CliRunner

from labqc.cli import app
from labqc.qc.synthetic import write_synthetic_lot

runner = CliRunner()
NOMINAL = {"E_inf": 165e3, "gamma": 0.97, "tau": 0.76}


def _spec(tmp_path, u_band, specimens=1):
    p = tmp_path / f"spec{u_band[0]:g}-{u_band[1]:g}-{specimens}.toml"
    p.write_text("[product]\nname = 'x'\ncode = 'STR'\n[conditions]\nR_m = 0.025\n"
                 "M_kg = 6.28\nV_min_m_s = 0.2\nV_max_m_s = 0.4\nthickness_m = inf\n"
                 f"[sampling]\nspecimens = {specimens}\nimpacts_per_specimen = 1\n"
                 f"[measured]\nu_max = {{ min = {u_band[0]}, max = {u_band[1]} }}\n")
    return p


def test_strict_exit_codes(tmp_path):
    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": NOMINAL}, velocities=(0.285,), lot_id="STR-1")
    base = ["qc", str(lot), "--register", "none", "--no-pdf", "--workers", "1", "--quiet"]
    cases = ((_spec(tmp_path, (1e-3, 1e-2)), 0, "PASS"), (_spec(tmp_path, (1e-3, 2e-3)), 3,
             "FAIL"), (_spec(tmp_path, (1e-3, 1e-2), specimens=2), 4, "INCOMPLETE"))
    for spec, code, verdict in cases:
        out = tmp_path / f"r{code}.pdf"
        res = runner.invoke(app, [*base, "--spec", str(spec), "--out", str(out), "--strict"])
        assert res.exit_code == code, (verdict, res.output)
        assert verdict in res.output
        res = runner.invoke(app, [*base, "--spec", str(spec), "--out", str(out)])
        assert res.exit_code == 0, (verdict, "without --strict", res.output)


def test_progress_is_plain_lines_without_a_terminal(tmp_path):
    """A redirected log gets whole lines, no carriage returns; a terminal gets one line
    rewritten in place."""
    import io
    import subprocess
    import sys

    from labqc.qc.console import progress_printer

    lot = tmp_path / "lot"
    write_synthetic_lot(lot, {"S1": NOMINAL}, velocities=(0.285,), lot_id="PRG-1")
    log = tmp_path / "qc.log"
    with open(log, "wb") as err:
        p = subprocess.run([sys.executable, "-m", "labqc.cli", "qc", str(lot), "--spec",
                            str(_spec(tmp_path, (1e-3, 1e-2))), "--register", "none",
                            "--no-pdf", "--workers", "1", "--out", str(tmp_path / "r.pdf")],
                           stdout=subprocess.PIPE, stderr=err, timeout=300)
    assert p.returncode == 0, p.stdout
    text = log.read_bytes()
    assert b"\r" not in text, text
    assert b"analysis 1/1\n" in text, text
    buf = io.StringIO()
    show, done = progress_printer(True, buf, terminal=True)
    show("analysis", 1, 2)
    show("analysis", 2, 2)
    done()
    got = buf.getvalue()
    assert got.count("\r") == 2 and got.startswith("\ranalysis") and got.endswith("\n"), got
    assert got.rstrip().endswith("analysis        2/2"), repr(got)
    quiet = io.StringIO()
    show, done = progress_printer(False, quiet)
    show("analysis", 1, 1)
    done()
    assert quiet.getvalue() == ""
