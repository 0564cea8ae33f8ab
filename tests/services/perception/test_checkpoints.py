"""The weights reader the tagger and the segmenter share (services/perception/checkpoints.py)."""

from __future__ import annotations

import pytest

from tsnav.services.perception import segmenter as S
from tsnav.services.perception import tagger as T


@pytest.mark.parametrize(
    ("model", "error", "how_to_train"),
    [
        (T.Tagger, T.TaggerWeightsError, "--train"),
        (S.Segmenter, S.SegmenterWeightsError, "tsnav train segmenter"),
    ],
)
def test_missing_or_unreadable_weights_are_a_clear_error(tmp_path, model, error, how_to_train):
    with pytest.raises(error, match=how_to_train):
        model(tmp_path / "nope.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(error, match="unreadable"):
        model(bad)
