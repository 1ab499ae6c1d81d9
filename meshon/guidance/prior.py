"""A diffusers text-to-image pipeline as the SDS prior: the prompt's embeddings, once, and the SDS loss of images.

Two kinds of pipeline work, told apart by whether they have a VAE:

* **latent** (Stable Diffusion 1.x / 2.x): images are encoded by the VAE (its posterior mean,
  scaled by ``scaling_factor``) at the UNet's ``sample_size * vae_scale_factor`` pixels;
* **pixel** (DeepFloyd IF stage I, 64 x 64): images in [-1, 1] at the UNet's ``sample_size``; a
  UNet that also predicts its variance (IF's 6 output channels) gives its first 3.

SDS (DreamFusion; MeshUp's form): t ~ U{t_min T .. t_max T}, z_t = sqrt(abar_t) z + sqrt(1 - abar_t) eps,
the classifier-free-guided prediction eps_hat = eps_u + s (eps_c - eps_u) with the UNet frozen and
no gradient through it (a v-predicting model's v is turned into eps), and the loss 0.5 || z - sg(z - w(t) (eps_hat - eps)) ||^2 / B, whose
gradient in z is w(t) (eps_hat - eps) -- the paper's grad_J L_SDS once it flows back through the
renderer and the Poisson solve.
"""

import json
import logging
from typing import Any

import torch

from meshon.guidance.config import SDSConfig
from meshon.guidance.weights import ModelUnavailable, how_to_provide, locate, model_device

log = logging.getLogger(__name__)

SKIPPED = ("safety_checker", "feature_extractor", "watermarker")  # pipeline parts SDS never uses: not loaded


def load_pipeline(cfg: SDSConfig, device: torch.device, dtype: torch.dtype) -> Any:
    """The pipeline of ``cfg.model`` from local files only; ModelUnavailable naming the model if it cannot load."""
    folder = locate(cfg.model)
    try:
        import diffusers
    except ImportError:
        raise ModelUnavailable("step4.sds needs the diffusers package: pip install 'meshon[sds]'") from None
    index = json.loads((folder / "model_index.json").read_text())
    skip = {name: None for name in SKIPPED if name in index}
    try:
        pipe = diffusers.DiffusionPipeline.from_pretrained(folder, local_files_only=True, torch_dtype=dtype,
                                                           variant=cfg.variant, **skip)
    except (OSError, ValueError, ImportError) as error:  # ImportError: e.g. a T5 tokenizer without sentencepiece
        raise ModelUnavailable(f"step4.sds.model={cfg.model!r} ({folder}) did not load: {error}. "
                               + how_to_provide(cfg.model)) from None
    missing = [n for n in ("unet", "scheduler", "tokenizer", "text_encoder") if getattr(pipe, n, None) is None]
    if missing or not hasattr(pipe, "encode_prompt") or not hasattr(pipe.scheduler, "alphas_cumprod"):
        raise ModelUnavailable(f"step4.sds.model={cfg.model!r} is a {type(pipe).__name__} without "
                               f"{missing or 'encode_prompt / a DDPM-style scheduler'}: SDS needs a text-to-image "
                               "pipeline such as Stable Diffusion 1.x/2.x or DeepFloyd IF stage I")
    return pipe.to(device)


class DiffusionPrior:
    """The frozen model and the prompt's embeddings (computed once); :meth:`sds` is the loss of a batch of views."""

    def __init__(self, cfg: SDSConfig, prompt: str) -> None:
        self.cfg, self.prompt = cfg, prompt
        self.device = model_device(cfg.device)
        self.dtype = torch.float16 if self.device.type == "cuda" and cfg.half_precision else torch.float32
        pipe = load_pipeline(cfg, self.device, self.dtype)
        self.pipeline_class = type(pipe).__name__
        with torch.no_grad():
            embeds = pipe.encode_prompt(prompt=prompt, device=self.device, num_images_per_prompt=1,
                                        do_classifier_free_guidance=True, negative_prompt=cfg.negative_prompt)
        if not (isinstance(embeds, tuple) and len(embeds) == 2 and all(isinstance(e, torch.Tensor) for e in embeds)):
            raise ModelUnavailable(f"step4.sds.model={cfg.model!r}: {self.pipeline_class}.encode_prompt does not give "
                                   "(prompt, negative) embeddings; supported: Stable Diffusion 1.x/2.x, DeepFloyd IF stage I")
        self.cond, self.uncond = (e.to(self.dtype) for e in embeds)  # (1, L, D) each
        self.unet = pipe.unet.eval().requires_grad_(False)
        self.vae = getattr(pipe, "vae", None)
        if self.vae is not None:
            self.vae = self.vae.eval().requires_grad_(False)
            self.size = int(self.unet.config.sample_size) * int(pipe.vae_scale_factor)
        else:
            self.size = int(self.unet.config.sample_size)
        self.channels = int(self.unet.config.in_channels)
        self.alphas = pipe.scheduler.alphas_cumprod.to(self.device, torch.float32)  # (T,) alphabar_t
        self.v_prediction = getattr(pipe.scheduler.config, "prediction_type", "epsilon") == "v_prediction"
        steps = len(self.alphas)
        self.t_range = (int(cfg.t_min * (steps - 1)), int(cfg.t_max * (steps - 1)))
        del pipe  # the text encoder is not needed any more
        log.info("step4: SDS with %s (%s, %s model at %d px) on %s/%s, prompt %r", cfg.model, self.pipeline_class,
                 "latent" if self.vae is not None else "pixel", self.size, self.device, self.dtype, prompt)

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """The model's input z (B, C, h, w) of grey-or-colour images (B, 3, H, W) in [0, 1]."""
        x = torch.nn.functional.interpolate(images, size=(self.size, self.size), mode="bilinear", antialias=True,
                                            align_corners=False)
        x = (2.0 * x - 1.0).to(self.dtype)
        if self.vae is None:
            return x
        return self.vae.encode(x).latent_dist.mean * self.vae.config.scaling_factor

    def sds(self, images: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """The SDS loss of images (B, 3, H, W) in [0, 1]: its value is 0.5 |w (eps_hat - eps)|^2 / B, its gradient the SDS one."""
        z = self.encode(images.to(self.device))  # (B, C, h, w)
        batch = len(z)
        t = torch.randint(self.t_range[0], self.t_range[1] + 1, (batch,), generator=generator,
                          device=generator.device).to(self.device)
        noise = torch.randn(z.shape, generator=generator, device=generator.device).to(self.device, self.dtype)
        with torch.no_grad():
            # z_t = sqrt(alphabar) z + sqrt(1 - alphabar) eps, the form every DDPM-trained UNet takes (whatever
            # sampler its pipeline ships: an Euler scheduler's add_noise is in its own sigma parametrization)
            a = self.alphas[t].view(-1, 1, 1, 1)
            noisy = (a.sqrt() * z.detach().float() + (1 - a).sqrt() * noise.float()).to(self.dtype)
            states = torch.cat([self.cond.expand(batch, -1, -1), self.uncond.expand(batch, -1, -1)])
            out = self.unet(torch.cat([noisy, noisy]), torch.cat([t, t]), encoder_hidden_states=states).sample
            pred_c, pred_u = out[:, : self.channels].float().chunk(2)  # a learned-variance UNet: its first C channels
            pred = pred_u + self.cfg.guidance_scale * (pred_c - pred_u)
            # a v-predicting model (SD 2.x at 768 px): eps = sqrt(alphabar) v + sqrt(1 - alphabar) z_t
            eps_hat = a.sqrt() * pred + (1 - a).sqrt() * noisy.float() if self.v_prediction else pred
            w = (1.0 - self.alphas[t]) if self.cfg.weighting == "sds" else torch.ones_like(self.alphas[t])
            grad = torch.nan_to_num(w.view(-1, 1, 1, 1) * (eps_hat - noise.float()))
        z = z.float()
        return 0.5 * ((z - (z - grad).detach()) ** 2).sum() / batch
