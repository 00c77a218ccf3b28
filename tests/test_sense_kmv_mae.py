"""KMV-MAE: view&tube masking counts, shapes, key-horizon batching, learning and determinism."""

import numpy as np
import pytest
import torch

from robohorizon_nodes.config import load_section
from robohorizon_nodes.sense.config import SenseConfig
from robohorizon_nodes.sense.key_horizon_batch import resample_horizon
from robohorizon_nodes.sense.keyframes import KeyHorizon
from robohorizon_nodes.sense.kmv_mae import KMVMAE, symexp, symlog
from robohorizon_nodes.sense.masking import ViewTubeMasker, control_setting, front_tokens_keep

torch.set_num_threads(1)


def tiny_cfg(**kw) -> SenseConfig:
    base = dict(stem_channels=(8, 8, 16, 16), width=32, decoder_width=32, encoder_depth=1, decoder_depth=1,
                heads=2, frames=4)
    base.update(kw)
    return load_section("sense", preset="cpu", overrides=base)


def test_view_tube_masks_three_views_and_95_percent_of_the_fourth():
    keep = ViewTubeMasker("view_tube")(64, 5, 4, 36, generator=torch.Generator().manual_seed(0))
    assert keep.shape == (64, 5, 4, 36)
    per_view = keep.sum(-1)  # (B, T, V) visible tokens per view
    # exactly one view visible per frame; 36 tokens -> floor(0.95 * 36) = 34 masked, 2 visible
    assert ((per_view > 0).sum(-1) == 1).all()
    assert set(per_view.unique().tolist()) == {0, 2}
    assert (keep.sum((1, 2, 3)) == 5 * 2).all()


def test_tube_masking_hides_the_same_tokens_in_every_frame():
    keep = ViewTubeMasker("view_tube")(32, 6, 4, 16, generator=torch.Generator().manual_seed(1))
    assert (keep == keep[:, :1]).all()
    # and the visible view is not always the same one across samples
    assert len(set(keep[:, 0].any(-1).float().argmax(-1).tolist())) > 1


def test_view_random_masking_redraws_per_frame_with_the_same_ratios():
    keep = ViewTubeMasker("view_random")(32, 6, 4, 16, generator=torch.Generator().manual_seed(2))
    per_view = keep.sum(-1)
    assert ((per_view > 0).sum(-1) == 1).all() and set(per_view.unique().tolist()) == {0, 1}
    assert not (keep == keep[:, :1]).all()


def test_single_view_masking_keeps_a_quarter_of_the_tokens():
    keep = ViewTubeMasker("single_view")(8, 3, 1, 16, generator=torch.Generator().manual_seed(3))
    assert (keep.sum(-1) == 4).all()


def test_control_setting_cuts_frames_apart_and_shows_only_the_whole_front_view():
    images = torch.randint(0, 256, (2, 3, 4, 64, 64, 3), dtype=torch.uint8)
    rewards = torch.arange(6, dtype=torch.float32).view(2, 3)
    frames, r, keep = control_setting(images, rewards, views=4, tokens=16)
    assert frames.shape == (6, 1, 4, 64, 64, 3) and r.shape == (6, 1) and keep.shape == (6, 1, 4, 16)
    assert torch.equal(frames[4, 0], images[1, 1]) and r[4, 0] == rewards[1, 1]
    assert keep[:, :, 0].all() and not keep[:, :, 1:].any()


def test_front_tokens_keep_shows_k_tube_tokens_of_the_front_view_only():
    keep = front_tokens_keep(5, 3, 4, 16, visible=4, generator=torch.Generator().manual_seed(0))
    assert (keep[:, :, 0].sum(-1) == 4).all() and not keep[:, :, 1:].any() and (keep == keep[:, :1]).all()
    with pytest.raises(ValueError):
        front_tokens_keep(1, 1, 4, 16, visible=17)


def test_a_control_batch_trains_exactly_the_encode_front_path():
    model = KMVMAE(tiny_cfg()).eval()
    images = torch.randint(0, 256, (2, 3, 4, 64, 64, 3), dtype=torch.uint8)
    frames, _, keep = control_setting(images, None, model.views, model.tokens)
    with torch.no_grad():
        latent = model(frames, keep=keep)["latent"]
        front = model.encode_front(frames[:, 0, 0])
    assert latent.shape == front.shape == (6, 16, 32)
    assert torch.allclose(latent, front, atol=1e-5)


@pytest.mark.parametrize("view", [1, 3])
def test_encode_view_is_the_full_pass_with_only_that_view_visible(view):
    model = KMVMAE(tiny_cfg()).eval()
    images = torch.randint(0, 256, (3, 1, 4, 64, 64, 3), dtype=torch.uint8)
    keep = torch.zeros(3, 1, 4, model.tokens, dtype=torch.bool)
    keep[:, :, view] = True
    with torch.no_grad():
        latent = model(images, keep=keep)["latent"]
        alone = model.encode_view(images[:, 0, view], view)
        assert not torch.allclose(alone, model.encode_view(images[:, 0, view], 0), atol=1e-3)  # its own embedding
    assert torch.allclose(latent, alone, atol=1e-5)
    with pytest.raises(ValueError):
        model.encode_view(images[:, 0, 0], 4)


@pytest.mark.parametrize("frames", [1, 2, 4])
def test_output_shapes_for_any_number_of_frames(frames):
    cfg = tiny_cfg()
    model = KMVMAE(cfg)
    images = torch.randint(0, 256, (3, frames, 4, 64, 64, 3), dtype=torch.uint8)
    out = model(images, torch.rand(3, frames), generator=torch.Generator().manual_seed(0))
    assert out["pred"].shape == (3, frames, 4, 3, 64, 64) == out["target"].shape
    assert out["reward_pred"].shape == (3, frames)
    assert out["keep"].shape == (3, frames, 4, 16)
    assert out["loss"].ndim == 0 and torch.isfinite(out["loss"])
    assert model.encode_front(images[:, 0, 0]).shape == (3, 16, 32)
    with pytest.raises(ValueError):
        model(torch.zeros(1, cfg.frames + 1, 4, 64, 64, 3, dtype=torch.uint8))


def test_variable_length_key_horizons_resample_to_fixed_frames_keeping_both_keyframes():
    rng = np.random.default_rng(0)
    for length in (2, 3, 4, 9, 40):
        h = KeyHorizon(10, 10 + length - 1)
        idx = resample_horizon(h, 4, rng)
        assert idx.shape == (4,)
        assert idx[0] == h.start and idx[-1] == h.end
        assert (np.diff(idx) >= 0).all() and (idx >= h.start).all() and (idx <= h.end).all()
        if length >= 4:
            assert len(set(idx.tolist())) == 4


def test_masked_views_do_not_leak_into_the_encoder():
    cfg = tiny_cfg()
    model = KMVMAE(cfg).eval()
    images = torch.randint(0, 256, (2, 4, 4, 64, 64, 3), dtype=torch.uint8)
    keep = model.masker(2, 4, 4, 16, generator=torch.Generator().manual_seed(0))
    changed = images.clone()
    hidden_views = ~keep.any(-1)  # (B, T, V)
    changed[hidden_views] = 255 - changed[hidden_views]  # alter only fully masked views
    with torch.no_grad():
        a = model(images, keep=keep)["pred"]
        b = model(changed, keep=keep)["pred"]
    assert torch.equal(a, b)


def test_symlog_round_trips():
    x = torch.tensor([-100.0, -1.0, 0.0, 0.5, 30.0])
    assert torch.allclose(symexp(symlog(x)), x, rtol=1e-5, atol=1e-5)


def _train(cfg, images, rewards, steps, seed=0):
    torch.manual_seed(seed)
    model = KMVMAE(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(seed)
    losses = []
    for _ in range(steps):
        out = model(images, rewards, generator=gen)
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        losses.append((out["recon_loss"].item(), out["reward_loss"].item()))
    return np.array(losses)


def test_loss_falls_on_a_tiny_fixed_batch():
    cfg = tiny_cfg()
    # A scene per sample: a per-view background colour and a bright square whose position moves over frames.
    images = torch.zeros(4, 4, 4, 64, 64, 3, dtype=torch.uint8)
    for b in range(4):
        for v in range(4):
            images[b, :, v] = torch.tensor([40 * v, 60 * b, 100])
            for t in range(4):
                y, x = 8 * b + 4 * t, 8 * v + 6 * t
                images[b, t, v, y:y + 16, x:x + 16] = 250
    rewards = torch.arange(16, dtype=torch.float32).view(4, 4) / 4
    losses = _train(cfg, images, rewards, 150)
    first, last = losses[:5].mean(0), losses[-5:].mean(0)
    assert last[0] < 0.7 * first[0], (first, last)  # reconstruction
    assert last[1] < 0.3 * first[1], (first, last)  # reward


def test_same_seed_gives_the_same_first_losses():
    cfg = tiny_cfg()
    images = torch.randint(0, 256, (2, 4, 4, 64, 64, 3), dtype=torch.uint8, generator=torch.Generator().manual_seed(5))
    rewards = torch.ones(2, 4)
    a = _train(cfg, images, rewards, 3, seed=7)
    b = _train(cfg, images, rewards, 3, seed=7)
    c = _train(cfg, images, rewards, 3, seed=8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_single_view_ablation_reconstructs_only_the_front_view():
    cfg = tiny_cfg(masking="single_view", frames=1)
    model = KMVMAE(cfg)
    out = model(torch.zeros(2, 1, 4, 64, 64, 3, dtype=torch.uint8), generator=torch.Generator().manual_seed(0))
    assert out["pred"].shape == (2, 1, 1, 3, 64, 64)
    assert (out["keep"].sum(-1) == 4).all()


def test_paper_preset_matches_the_paper_sizes():
    cfg = load_section("sense", preset="paper")
    assert (cfg.encoder_depth, cfg.decoder_depth, cfg.width, cfg.resolution) == (8, 6, 256, 96)
    assert cfg.tokens_per_view == 36


def test_stem_tokens_carry_image_content_comparable_to_positions_at_init():
    # With PyTorch's default conv init the content varied ~0.006x as much as the positions and learning stalled.
    model = KMVMAE(load_section("sense", preset="cpu"))
    g = torch.Generator().manual_seed(0)
    images = torch.randint(0, 256, (8, 64, 64, 3), dtype=torch.uint8, generator=g)
    with torch.no_grad():
        tokens = model.stem(model.normalise(images))  # (8, N, D)
    content = tokens.std(0).mean().item()  # how much a token changes with the image
    assert content > 0.2 * model.enc_pos.std().item(), content
