import pytest

from rrr3_gym._layout import fields, offsets


def test_offsets_lay_fields_end_to_end():
    assert offsets(a=3, b=1, c=9) == (0, 3, 4, 13)
    assert fields(a=3, b=1) == (("a", 0, 3), ("b", 3, 1))


@pytest.mark.parametrize("size", [0, -1, 1.5, True])
def test_offsets_reject_bad_sizes(size):
    with pytest.raises(ValueError, match="field 'a' must have a positive int size"):
        offsets(a=size)
