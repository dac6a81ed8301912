"""`nhtrack reproduce`: the paper's figures and the summary."""
import subprocess
import sys


def test_console_script_reproduce_writes_six_figures(tmp_path):
    """The installed entry point, in a real subprocess."""
    proc = subprocess.run([sys.executable, "-m", "nhtrack.cli", "reproduce", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    pngs = sorted(tmp_path.glob("*.png"))
    assert len(pngs) == 6
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 20_000 for p in pngs)
    summary = (tmp_path / "summary.md").read_text()
    assert "circle (Figs. 4-6) | OK" in summary and "point, law as printed (Figs. 1-3) | OK" in summary
