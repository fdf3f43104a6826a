import pytest

from tmm_prob.assist.prompts import PROMPT_STYLES, build_prompt, parse_bool_reply, parse_list_reply

NAMES = ["plate", "washing sponge", "remote control"]


@pytest.mark.parametrize(
    "text, expected",
    [
        ('{"relevant": ["plate"]}', {"plate"}),
        ('first {"x": 1} then {"relevant": ["Washing Sponge", "a plate", "spoon"]}', {"plate", "washing sponge"}),
        ('```json\n{"objects": ["plates"]}\n```', {"plate"}),
        ('Relevant: ["remote control"]', {"remote control"}),
        ("Final answer: none of them", set()),
        ("**Answer:** plate and remote control", {"plate", "remote control"}),
        ("I cannot tell.", None),
    ],
)
def test_parse_list_reply(text, expected):
    assert parse_list_reply(text, NAMES) == expected


@pytest.mark.parametrize(
    "text, first, expected",
    [
        ('{"relevant": true}', False, True),
        ('reasoning... {"relevant": "no"}', False, False),
        ("Yes, because you need it. Without it, no dishes get clean.", True, True),
        ("It is used here, so the answer is yes.", False, True),
        ("maybe", False, None),
    ],
)
def test_parse_bool_reply(text, first, expected):
    assert parse_bool_reply(text, first_word=first) is expected


def test_build_prompt_styles():
    assert PROMPT_STYLES == ("list_cot", "single_cot", "single_binary")
    p = build_prompt("list_cot", "washing the dishes", NAMES)
    assert "washing the dishes" in p and "plate, washing sponge, remote control" in p and '"relevant"' in p
    assert "yes or no" in build_prompt("single_binary", "reading a book", "book")
    with pytest.raises(ValueError, match="style must be one of"):
        build_prompt("haiku", "reading a book", "book")
