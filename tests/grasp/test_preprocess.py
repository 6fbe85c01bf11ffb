"""The input-normalisation contract: the one normalisation gflab prepares, and clear refusals of any other."""

from __future__ import annotations

import pytest

from gflab.grasp.preprocess import INPUT_NORM, check_input_norm


def test_only_the_default_normalisation_passes():
    check_input_norm({"input_norm": INPUT_NORM})
    check_input_norm({})  # older checkpoints without the key
    check_input_norm(None)
    with pytest.raises(ValueError, match=r"^model was trained with input normalisation 'depth-minus-median'"):
        check_input_norm({"input_norm": "depth-minus-median"})


def test_a_removed_experiments_normalisation_names_the_experiment():
    with pytest.raises(ValueError) as info:
        check_input_norm({"input_norm": "gflab-v2:depth-inpaint-minus-support-plane-clip1,rgb-div255-minus-mean"})
    msg = str(info.value)
    assert msg.startswith("made with the table depth reference, removed from gflab (see docs/RESULTS.md); ")
    assert "retrain" in msg
