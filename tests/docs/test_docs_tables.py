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


def test_every_picture_the_docs_show_is_made_by_make_docs_images():
    """Each image a doc shows exists in docs/images, and is one make docs-images writes."""
    import re
    from conftest import ROOT
    from tools import doc_examples, docs_images
    made = set()
    for name, fn in docs_images.FIGURES.items():
        made |= set(getattr(fn, "writes", (f"{name}.png",)))
    for path in doc_examples.doc_files(str(ROOT)):
        text = (ROOT / path).read_text()
        for image in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
            target = (ROOT / path).parent / image
            assert target.exists(), f"{path}: shows {image}, which is missing: run make docs-images"
            assert target.name in made, f"{path}: {image} is not made by tools/docs_images.py"


def test_every_link_between_the_docs_leads_to_a_file():
    import os
    import re
    from conftest import ROOT
    from tools import doc_examples
    for path in doc_examples.doc_files(str(ROOT)):
        text = (ROOT / path).read_text()
        for link in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if not link.startswith(("http://", "https://")):
                target = os.path.normpath(os.path.join(ROOT, os.path.dirname(path), link))
                assert os.path.exists(target), f"{path}: the link {link} leads nowhere"
