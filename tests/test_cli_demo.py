"""``zonojax demo`` runs, checks what it claims and writes its picture."""

from zonojax.cli import main


def test_demo_writes_png_and_passes_its_checks(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert main(["demo", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "FAIL" not in text and text.count("[ok]") >= 6
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_no_command_prints_help(capsys):
    assert main([]) == 1
    assert "usage" in capsys.readouterr().out
