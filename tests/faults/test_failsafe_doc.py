"""docs/failsafes.md: the generated text is format_table's; a rewrite keeps the hand-written end."""

from __future__ import annotations

from pathlib import Path

from rovapp.demo.failsafe_doc import KEPT_MARKER, format_table, write_table

ROOT = Path(__file__).resolve().parents[2]


def _without_rows(text: str) -> list[str]:
    return [line for line in text.splitlines() if not line.startswith("| `")]


def test_the_page_is_the_generated_text_and_then_the_kept_sections() -> None:
    page = (ROOT / "docs" / "failsafes.md").read_text(encoding="utf-8")
    generated, marker, kept = page.partition(KEPT_MARKER)
    assert marker, "docs/failsafes.md has lost its marker"
    # Every line but the measured rows is format_table's (the rows need the scenario runs).
    assert _without_rows(generated.rstrip("\n")) == _without_rows(format_table([]))
    assert "## Under CPU load" in kept


def test_write_table_keeps_everything_from_the_marker_on(tmp_path: Path) -> None:
    page = tmp_path / "failsafes.md"
    tail = f"{KEPT_MARKER}\n\n## Under CPU load\n\nmeasured by hand\n"
    page.write_text("# an old table\n\n| `x` | ... |\n\n" + tail, encoding="utf-8")
    write_table(page, [])
    assert page.read_text(encoding="utf-8") == format_table([]) + "\n" + tail
    write_table(page, [])  # idempotent
    assert page.read_text(encoding="utf-8") == format_table([]) + "\n" + tail


def test_write_table_on_a_page_without_the_marker_writes_the_table_alone(tmp_path: Path) -> None:
    page = tmp_path / "failsafes.md"
    write_table(page, [])
    assert page.read_text(encoding="utf-8") == format_table([])
    page.write_text("hand-written, no marker\n", encoding="utf-8")
    write_table(page, [])
    assert page.read_text(encoding="utf-8") == format_table([])
