"""The docs' parameter tables are the product's parameter tables (tools/docs_tables.py writes them)."""

from tools import docs_tables


def test_the_docs_tables_are_up_to_date(capsys):
    code = docs_tables.main(["--check"])
    assert code == 0, capsys.readouterr().out


def test_a_changed_or_empty_table_is_written():
    for body in ("| stale |\n", ""):
        text = f"<!-- table:muscle-parameters -->\n{body}<!-- /table:muscle-parameters -->"
        new = docs_tables.rewrite(text)
        assert "| stale |" not in new and "`ELASTICITY CONSTANT (H)`" in new
        assert docs_tables.rewrite(new) == new
