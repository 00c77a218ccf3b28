"""KMV-MAE: key-horizon multi-view masked autoencoder (paper §3.3, Eq. 1 and L^kmvmae).

    images (B, T, V, H, W, 3) uint8 --normalise--> conv stem (per frame and view) -> tokens (B, T, V, N, D)
      + 2-D sin-cos position + learnable view embedding + learnable frame embedding
      --view&tube mask--> visible tokens (B, K, D) --ViT encoder--> z (B, K, D)
      --linear to decoder width, scatter into mask tokens, add the decoder's own position/view/frame embeddings,
        append one reward token per frame--> (B, T*V*N + T, Dd) --ViT decoder-->
      pixel head: 16x16x3 patch per token (all views, all frames);  reward head: symlog reward per frame.

Loss (the NLLs of the paper under unit-variance Gaussians): MSE of the normalised pixels of *every* token of every
view (MV-MWM reconstructs all pixels, not only masked ones, because masking hides conv features and not pixels)
plus ``reward_loss_scale`` x MSE between the predicted and the symlog of the true reward (DreamerV3's symlog).

Where the paper is silent the MV-MWM defaults apply: inputs normalised with ImageNet mean/std, fixed sin-cos
positions, learnable view and frame embeddings, mask tokens concatenated before the decoder.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from robohorizon_nodes.sense.config import SenseConfig
from robohorizon_nodes.sense.conv_stem import PATCH, ConvStem, patchify, unpatchify
from robohorizon_nodes.sense.masking import ViewTubeMasker, control_setting
from robohorizon_nodes.sense.vit import ViT, init_weights, sincos_2d

NUM_VIEWS = 4


def symlog(x: torch.Tensor) -> torch.Tensor:
    return torch.sign(x) * torch.log1p(torch.abs(x))


def symexp(x: torch.Tensor) -> torch.Tensor:
    return torch.sign(x) * torch.expm1(torch.abs(x))


class KMVMAE(nn.Module):
    def __init__(self, cfg: SenseConfig):
        super().__init__()
        self.cfg = cfg
        self.views = 1 if cfg.masking == "single_view" else NUM_VIEWS
        self.side = cfg.tokens_per_side
        self.tokens = cfg.tokens_per_view
        d, dd = cfg.width, cfg.decoder_width
        self.masker = ViewTubeMasker.from_config(cfg)
        self.register_buffer("pixel_mean", torch.tensor(cfg.pixel_mean).view(3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor(cfg.pixel_std).view(3, 1, 1), persistent=False)

        self.stem = ConvStem(tuple(cfg.stem_channels), d)
        self.register_buffer("enc_pos", sincos_2d(self.side, d), persistent=False)
        self.enc_view = nn.Parameter(torch.zeros(self.views, d))
        self.enc_frame = nn.Parameter(torch.zeros(cfg.frames, d))
        self.encoder = ViT(d, cfg.encoder_depth, cfg.heads, cfg.mlp_ratio)

        self.enc_to_dec = nn.Linear(d, dd)
        self.mask_token = nn.Parameter(torch.zeros(dd))
        self.reward_token = nn.Parameter(torch.zeros(dd))
        self.register_buffer("dec_pos", sincos_2d(self.side, dd), persistent=False)
        self.dec_view = nn.Parameter(torch.zeros(self.views, dd))
        self.dec_frame = nn.Parameter(torch.zeros(cfg.frames, dd))
        self.decoder = ViT(dd, cfg.decoder_depth, cfg.heads, cfg.mlp_ratio)
        self.pixel_head = nn.Linear(dd, PATCH * PATCH * 3)
        self.reward_head = nn.Linear(dd, 1)

        init_weights(self)
        for p in (self.enc_view, self.enc_frame, self.mask_token, self.reward_token, self.dec_view, self.dec_frame):
            nn.init.normal_(p, std=0.02)

    # ---- pixels <-> tensors ------------------------------------------------------------------------------------
    def normalise(self, images: torch.Tensor) -> torch.Tensor:
        """(..., H, W, 3) uint8 on any device -> (..., 3, H, W) float on the model's, ImageNet-normalised."""
        x = images.to(self.pixel_mean.device).to(torch.float32).div(255.0).movedim(-1, -3)
        return (x - self.pixel_mean) / self.pixel_std

    def denormalise(self, x: torch.Tensor) -> torch.Tensor:
        """(..., 3, H, W) normalised -> (..., H, W, 3) uint8."""
        x = x * self.pixel_std + self.pixel_mean
        return x.clamp(0, 1).mul(255).round().to(torch.uint8).movedim(-3, -1)

    def _check(self, images: torch.Tensor) -> torch.Tensor:
        if images.ndim != 6 or images.shape[-1] != 3:
            raise ValueError(f"images must be (B, T, V, H, W, 3), got {tuple(images.shape)}")
        if images.shape[1] > self.cfg.frames:
            raise ValueError(f"{images.shape[1]} frames per sample but the model has {self.cfg.frames} frame slots")
        if images.shape[3] != self.cfg.resolution or images.shape[4] != self.cfg.resolution:
            raise ValueError(f"images are {images.shape[3]}x{images.shape[4]}, model expects {self.cfg.resolution}")
        if self.views == 1:
            images = images[:, :, :1]  # single-view MAE (MWM): the front camera only
        elif images.shape[2] != NUM_VIEWS:
            raise ValueError(f"expected {NUM_VIEWS} views, got {images.shape[2]}")
        return images

    # ---- encoder -----------------------------------------------------------------------------------------------
    def _tokens(self, x: torch.Tensor, first_view: int = 0) -> torch.Tensor:
        """(B, T, V, 3, H, W) normalised -> (B, T, V, N, D) stem tokens with encoder embeddings added; the V views
        are views ``first_view`` .. ``first_view + V - 1`` (one camera alone: V = 1 from its own index)."""
        b, t, v = x.shape[:3]
        tok = self.stem(x.flatten(0, 2)).view(b, t, v, self.tokens, -1)
        return (tok + self.enc_pos + self.enc_view[first_view:first_view + v, None, :]
                + self.enc_frame[:t, None, None, :])

    def encode_front(self, images: torch.Tensor, grad: bool = False) -> torch.Tensor:
        """World-model features from the front camera alone: (B, H, W, 3) uint8 -> (B, N, D).

        The other views are masked (absent), every front token is visible, frame slot 0. This is how the paper
        controls from one camera after multi-view pretraining; the pretrainer's control batches
        (``control_batch_fraction``, ``masking.control_setting``) train exactly this path.
        """
        return self.encode_view(images, 0, grad)

    def encode_view(self, images: torch.Tensor, view: int, grad: bool = False) -> torch.Tensor:
        """Features of one camera alone, the others masked: (B, H, W, 3) uint8 of view index ``view`` (VIEW_NAMES
        order) -> (B, N, D). View 0 is ``encode_front``; the others serve probes of what each camera's tokens hold
        (benchmarks/feature_probe.py --view), not the policy."""
        if not 0 <= view < self.views:
            raise ValueError(f"view {view}: this model has views 0..{self.views - 1}")
        with torch.set_grad_enabled(grad):
            x = self.normalise(images)[:, None, None]  # (B, 1, 1, 3, H, W)
            return self.encoder(self._tokens(x, first_view=view)[:, 0, 0])

    def drop_decoder(self) -> "KMVMAE":
        """Keep only what ``encode_front`` reads (FRONT_ENCODER_MODULES) and return self: a policy encodes and never
        reconstructs, so it need not hold the decoder (at the paper preset 5.0 M of the 12.1 M parameters).
        ``forward`` then raises; ``state_dict()`` holds the front encoder's keys alone, as the policy bundle's
        ``mae.*`` do."""
        for name in DECODER_MODULES:
            delattr(self, name)
        return self

    @property
    def encoder_only(self) -> bool:
        """Whether drop_decoder took the reconstruction's parts away."""
        return not hasattr(self, "decoder")

    # ---- full pass ---------------------------------------------------------------------------------------------
    def forward(self, images: torch.Tensor, rewards: torch.Tensor | None = None, keep: torch.Tensor | None = None,
                generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """images (B, T, V, H, W, 3) uint8, rewards (B, T) float or None, keep (B, T, V, N) bool or None (drawn).

        Returns loss, recon_loss, reward_loss (scalars), pred (B, T, V, 3, H, W) normalised, target (same),
        reward_pred (B, T) in reward units (symexp of the head), keep (B, T, V, N), latent (B, K, D) the encoder's
        output for the K visible tokens (in the control setting of ``masking.control_setting`` this equals
        ``encode_front`` of each frame).
        """
        if self.encoder_only:
            raise RuntimeError("this KMV-MAE holds its front encoder only (drop_decoder): it encodes, it cannot "
                               "reconstruct")
        images = self._check(images)
        b, t, v = images.shape[:3]
        x = self.normalise(images)  # (B, T, V, 3, H, W)
        tok = self._tokens(x)
        if keep is None:    # drawn on the CPU (its generator is), used where the tokens are
            keep = self.masker(b, t, v, self.tokens, generator=generator)
        keep = keep.to(tok.device)
        flat_keep = keep.reshape(b, -1)
        k = int(flat_keep[0].sum())
        if not bool((flat_keep.sum(1) == k).all()):
            raise ValueError("every sample must keep the same number of tokens")
        visible = tok.reshape(b, t * v * self.tokens, -1)[flat_keep].view(b, k, -1)
        z = self.encoder(visible)

        dd = self.cfg.decoder_width
        seq = self.mask_token.expand(b, t * v * self.tokens, dd).clone()
        seq[flat_keep] = self.enc_to_dec(z).reshape(b * k, dd)
        seq = seq.view(b, t, v, self.tokens, dd) + self.dec_pos + self.dec_view[:v, None, :] \
            + self.dec_frame[:t, None, None, :]
        reward_tokens = self.reward_token + self.dec_frame[:t]  # (T, Dd)
        seq = torch.cat([seq.reshape(b, -1, dd), reward_tokens.expand(b, t, dd)], dim=1)
        out = self.decoder(seq)

        patches = self.pixel_head(out[:, : t * v * self.tokens])  # (B, T*V*N, P)
        target = patchify(x.flatten(0, 2)).view(b, -1, patches.shape[-1])
        recon_loss = F.mse_loss(patches, target)
        reward_sym = self.reward_head(out[:, t * v * self.tokens:]).squeeze(-1)  # (B, T)
        if rewards is not None:
            reward_loss = F.mse_loss(reward_sym, symlog(rewards.to(reward_sym.device, reward_sym.dtype)))
        else:
            reward_loss = torch.zeros((), device=out.device)
        loss = recon_loss + self.cfg.reward_loss_scale * reward_loss
        pred = unpatchify(patches.reshape(b * t * v, self.tokens, -1), self.side).view(b, t, v, 3, *x.shape[-2:])
        return {"loss": loss, "recon_loss": recon_loss.detach(), "reward_loss": reward_loss.detach(),
                "pred": pred, "target": x, "reward_pred": symexp(reward_sym), "keep": keep,
                "latent": z}


def training_loss(model: KMVMAE, images: torch.Tensor, rewards: torch.Tensor, rng,
                  generator: torch.Generator | None) -> tuple[dict[str, torch.Tensor], bool]:
    """One training batch's forward pass (pretraining and online training share it): with probability
    ``control_batch_fraction`` a control batch (single frames, front view visible, other views hidden -- the
    setting ``encode_front`` is used in; no draw at 0, so literal-paper runs keep their RNG stream), else the
    configured view&tube mask. images (B, T, V, H, W, 3) uint8, rewards (B, T), rng a numpy Generator ->
    (``forward``'s dict, whether it was a control batch)."""
    cfg = model.cfg
    control = model.views > 1 and cfg.control_batch_fraction > 0 and rng.random() < cfg.control_batch_fraction
    if control:
        images, rewards, keep = control_setting(images, rewards, model.views, model.tokens)
        return model(images, rewards, keep=keep), True
    return model(images, rewards, generator=generator), False


FRONT_ENCODER_MODULES = ("stem", "enc_view", "enc_frame", "encoder")  # what encode_front reads (enc_pos is fixed)
DECODER_MODULES = ("enc_to_dec", "mask_token", "reward_token", "dec_pos", "dec_view", "dec_frame", "decoder",
                   "pixel_head", "reward_head")  # what only the reconstruction (forward) reads


def front_encoder_state(model: KMVMAE) -> dict[str, torch.Tensor]:
    """The weights ``encode_front`` depends on (copies): the policy bundle's ``mae.*`` under agent.mae_online."""
    return {k: v.detach().cpu().clone() for k, v in model.state_dict().items()
            if k.split(".", 1)[0] in FRONT_ENCODER_MODULES}
