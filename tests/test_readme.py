"""The README's generated sections are current: the port and parameter tables come from the spec."""
from grindfmu.build_tools.readme import README, SECTIONS, render, section_names


def test_every_generated_section_of_the_readme_is_current():
    text = README.read_text(encoding="utf-8")
    assert sorted(section_names(text)) == sorted(SECTIONS)  # each section stands in the README once
    assert render(text) == text, "README.md is stale: run python -m grindfmu.build_tools.readme"


def test_a_stale_section_is_seen_and_rewritten():
    stale = "a\n<!-- generated:plant-ports -->\n| old |\n<!-- end:plant-ports -->\nb\n"
    fresh = render(stale)
    assert "| old |" not in fresh and "`voltage`" in fresh and fresh.startswith("a\n") and fresh.endswith("b\n")
