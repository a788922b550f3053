"""The Chapters 7-9 reproduction names are registered (the full runs are ``refswarm reproduce``)."""

from refswarm.missions.reproduce.registry import examples

NAMES = (
    "ch7-ex1", "ch7-ex2", "ch7-ex3", "ch7-quantized", "ch8-ex1",
    "ch8-ex2", "ch8-ex3", "ch9-ex1", "ch9-ex2", "ch9-ex3",
)  # fmt: skip


def test_all_names_registered():
    table = examples()
    for name in NAMES:
        assert name in table
        assert table[name].title
