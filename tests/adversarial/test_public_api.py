"""The public surface of ``adversarial`` is short and sorted."""

import adversarial


def test_all_is_sorted_and_importable():
    assert adversarial.__all__ == sorted(adversarial.__all__)
    for name in adversarial.__all__:
        assert hasattr(adversarial, name), name
