"""The compact segmenter: shapes, widening, class weights, training, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from smallobs_lite.segmenter.model import (
    CompactSegmenter,
    class_weights,
    load_checkpoint,
    save_checkpoint,
    train_step,
    widen_first_conv,
)


def test_shapes_and_size():
    m = CompactSegmenter(4)
    n = sum(p.numel() for p in m.parameters())
    assert 2e5 < n < 1e6  # "a few hundred thousand"
    for h, w in ((64, 96), (45, 80), (180, 320)):
        assert m(torch.zeros(1, 4, h, w)).shape == (1, 3, h, w)
    with pytest.raises(ValueError, match="in_channels"):
        CompactSegmenter(5)


def test_widen_first_conv_keeps_the_function():
    torch.manual_seed(0)
    rgb = CompactSegmenter(3).eval()
    wide = widen_first_conv(rgb).eval()
    x = torch.rand(2, 3, 32, 48)
    cm = torch.rand(2, 1, 32, 48)
    with torch.no_grad():
        np.testing.assert_allclose(wide(torch.cat([x, cm], 1)).numpy(), rgb(x).numpy(),
                                   atol=1e-5)
    mean = widen_first_conv(rgb, init="mean")
    w = mean.first_conv.weight
    torch.testing.assert_close(w[:, 3], w[:, :3].mean(1))
    assert rgb.first_conv.weight.shape[1] == 3  # the original is untouched
    with pytest.raises(ValueError, match="3-channel"):
        widen_first_conv(wide)


def test_class_weights_are_bounded():
    w = class_weights([600_000, 300_000, 900])
    assert w[2] > w[1] > w[0]
    assert w.max() < 1 / np.log(1.02) + 1e-4
    with pytest.raises(ValueError):
        class_weights([1, 2])


def test_a_few_iterations_reduce_the_loss():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    # A learnable toy task: obstacle where the confidence channel is high.
    x = torch.rand(4, 4, 32, 32, generator=g)
    y = torch.ones(4, 32, 32, dtype=torch.long)
    y[:, 16:] = 0
    y[x[:, 3] > 0.9] = 2
    model = CompactSegmenter(4, widths=(8, 16, 16, 16))
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    w = class_weights(np.bincount(y.ravel().numpy(), minlength=3))
    losses = [train_step(model, opt, x, y, w, generator=g) for _ in range(40)]
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5])


def test_checkpoint_round_trip_and_mismatch(tmp_path):
    m = CompactSegmenter(4, widths=(8, 16, 16, 16)).eval()
    p = save_checkpoint(tmp_path / "ckpt.pt", m, {"input": "rgb+cm"})
    back, cfg = load_checkpoint(p, in_channels=4)
    assert cfg["input"] == "rgb+cm"
    x = torch.rand(1, 4, 16, 16)
    torch.testing.assert_close(back.eval()(x), m(x))
    with pytest.raises(ValueError, match="4 input channels.*expected 3"):
        load_checkpoint(p, in_channels=3)
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="bad.pt"):
        load_checkpoint(tmp_path / "bad.pt")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "none.pt")


def test_every_network_is_built_from_its_configuration(tmp_path):
    """One factory (issue: one place composes): build_model makes what CompactSegmenter
    makes from the same seed, a checkpoint's configuration rebuilds the network it saved,
    and a broken one is refused naming the file and the field."""
    from smallobs_lite.params import TrainParams
    from smallobs_lite.segmenter.model import (
        build_model,
        load_checkpoint,
        model_from_config,
        save_checkpoint,
    )

    torch.manual_seed(3)
    a = build_model(4, TrainParams(widths=(8, 16, 16, 16)))
    torch.manual_seed(3)
    b = CompactSegmenter(4, widths=(8, 16, 16, 16))
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert ka == kb and torch.equal(va, vb)
    assert a.config == {"in_channels": 4, "widths": [8, 16, 16, 16]}
    assert model_from_config(a.config).config == a.config
    path = save_checkpoint(tmp_path / "m.pt", a, {"input": "rgb+cm"})
    m, cfg = load_checkpoint(path)
    assert cfg["widths"] == [8, 16, 16, 16] and m.config == a.config
    with pytest.raises(ValueError, match="widths: expected 4 positive integers"):
        model_from_config({"in_channels": 4, "widths": [8, 16]})
    with pytest.raises(ValueError, match="in_channels: expected 3"):
        model_from_config({"in_channels": 5, "widths": [8, 16, 16, 16]})
    with pytest.raises(ValueError, match=r"lacks \['widths'\]"):
        model_from_config({"in_channels": 4})
    import json

    bad = torch.load(path, weights_only=True)
    bad["config_json"] = json.dumps({"in_channels": 4, "widths": [8, 0, 16, 16]})
    torch.save(bad, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match=r"bad\.pt: widths"):
        load_checkpoint(tmp_path / "bad.pt")
