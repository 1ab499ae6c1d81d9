"""Tiny randomly initialised diffusion pipelines built from configs and saved with ``save_pretrained``.

They stand in for Stable Diffusion (latent) and DeepFloyd IF stage I (pixel) where no weights can
be downloaded: the tests, and the CPU cost of MeshOn's side of SDS (:mod:`benchmarks.sds`). A few
MB each; their text encoder is a 2-layer CLIP over single bytes (IF's T5 tokenizer would need a
sentencepiece model file).
"""

import json
from pathlib import Path
from typing import Any

import torch


def byte_tokenizer(folder: Path, max_length: int | None = None) -> tuple[Any, list[str]]:
    """A CLIP tokenizer over single bytes (no merges) and its vocabulary, written into ``folder``."""
    from transformers import CLIPTokenizer
    from transformers.models.clip.tokenization_clip import bytes_to_unicode

    symbols = list(bytes_to_unicode().values())
    vocab = [*symbols, *(s + "</w>" for s in symbols), "<|startoftext|>", "<|endoftext|>"]
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "vocab.json").write_text(json.dumps({s: i for i, s in enumerate(vocab)}))
    (folder / "merges.txt").write_text("#version: 0.2\n")
    extra = {} if max_length is None else {"model_max_length": max_length}
    return CLIPTokenizer(str(folder / "vocab.json"), str(folder / "merges.txt"), **extra), vocab


def text_encoder(folder: Path) -> tuple[Any, Any]:
    from transformers import CLIPTextConfig, CLIPTextModel

    tokenizer, vocab = byte_tokenizer(folder, max_length=77)  # diffusers pads prompts to model_max_length
    config = CLIPTextConfig(vocab_size=len(vocab), hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                            num_attention_heads=2, max_position_embeddings=77,
                            bos_token_id=vocab.index("<|startoftext|>"), eos_token_id=vocab.index("<|endoftext|>"))
    return tokenizer, CLIPTextModel(config).eval()


def unet(channels: int, out_channels: int) -> Any:
    from diffusers import UNet2DConditionModel

    return UNet2DConditionModel(sample_size=32, in_channels=channels, out_channels=out_channels, layers_per_block=1,
                                block_out_channels=(32, 64), down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"),
                                up_block_types=("CrossAttnUpBlock2D", "UpBlock2D"), cross_attention_dim=32,
                                attention_head_dim=8, norm_num_groups=8)


def save_tiny_sd(folder: Path, seed: int = 0) -> Path:
    """A StableDiffusionPipeline (VAE 64 px -> 4 x 32 x 32 latents, DDPM scheduler) saved into ``folder``."""
    from diffusers import AutoencoderKL, DDPMScheduler, StableDiffusionPipeline

    torch.manual_seed(seed)
    tokenizer, encoder = text_encoder(folder / "_vocab")
    vae = AutoencoderKL(in_channels=3, out_channels=3, down_block_types=("DownEncoderBlock2D",) * 2,
                        up_block_types=("UpDecoderBlock2D",) * 2, block_out_channels=(32, 64), latent_channels=4,
                        norm_num_groups=8, sample_size=64)
    pipe = StableDiffusionPipeline(vae=vae, text_encoder=encoder, tokenizer=tokenizer, unet=unet(4, 4),
                                   scheduler=DDPMScheduler(num_train_timesteps=1000, clip_sample=False),
                                   safety_checker=None, feature_extractor=None, requires_safety_checker=False)
    pipe.save_pretrained(folder)
    return folder


def save_tiny_if(folder: Path, seed: int = 0) -> Path:
    """An IFPipeline (pixel UNet 3 -> 6 channels: the learned variance, 32 px; IF's DDPM schedule) saved into ``folder``."""
    from diffusers import DDPMScheduler, IFPipeline

    torch.manual_seed(seed)
    tokenizer, encoder = text_encoder(folder / "_vocab")
    scheduler = DDPMScheduler(num_train_timesteps=1000, beta_schedule="squaredcos_cap_v2",
                              variance_type="learned_range", clip_sample=True)
    pipe = IFPipeline(tokenizer=tokenizer, text_encoder=encoder, unet=unet(3, 6), scheduler=scheduler,
                      safety_checker=None, feature_extractor=None, watermarker=None, requires_safety_checker=False)
    pipe.save_pretrained(folder)
    return folder
