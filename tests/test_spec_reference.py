"""docs/spec-reference.md is generated from the spec classes and cannot drift from them."""

import dataclasses
from pathlib import Path

from campaigns.spec.spec_reference import attribute_docs, spec_reference
from campaigns.spec.loop_spec import LoopSpec
from controllers import CONTROLLER_TYPES, PLANT_TYPES

DOC = Path(__file__).resolve().parents[1] / "docs" / "spec-reference.md"


def test_checked_in_reference_equals_the_generated_text():
    # Regenerate with: python -c "from campaigns.spec.spec_reference import spec_reference; print(spec_reference(), end='')"
    #   > docs/spec-reference.md
    assert DOC.read_text(encoding="utf-8") == spec_reference()


def test_every_registered_key_is_documented():
    text = spec_reference()
    for r in PLANT_TYPES.values():
        assert all(f"`{p}`" in text for p in r.presets)
        assert all(f"| `{f.name}` |" in text for f in dataclasses.fields(r.parameters))
    for r in CONTROLLER_TYPES.values():
        assert f'`type = "{r.name}"`' in text and all(f"`{k}`" in text for k in r.keys)
    assert all(f"| `{k}` |" in text for k in LoopSpec.KEYS)


def test_attribute_docs_reads_numpydoc_groups():
    # "a, b : type" documents both names with the same text.
    docs = attribute_docs(LoopSpec)
    assert set(docs) == set(LoopSpec.KEYS) and "Sample time [s]" in docs["dt"]
