"""Tiny random CLIP, LLaVA and diffusion models built from configs, saved to temporary folders (fixtures for every test).

Nothing is downloaded: the models are randomly initialised, a few kilobytes each.
"""


import pytest
import torch

TEXT = "a hat on a bunny"
PROMPT = 'USER: <image>\nDoes this figure show "a hat on a bunny"? Please answer yes or no. ASSISTANT:'
CHAT_TEMPLATE = (
    "{% for m in messages %}<|user|> {% for c in m['content'] %}{% if c['type'] == 'image' %}<image>\n"
    "{% else %}{{ c['text'] }}{% endif %}{% endfor %}{% endfor %}{% if add_generation_prompt %} <|assistant|>{% endif %}"
)
CHAT_PROMPT = '<|user|> <image>\nDoes this figure show "a hat on a bunny"? Please answer yes or no. <|assistant|>'
WORDS = [
    "<unk>",
    "<pad>",
    "<image>",
    "<|user|>",
    "<|assistant|>",
    "USER",
    "ASSISTANT",
    ":",
    "Does",
    "this",
    "figure",
    "show",
    '"',
    '"?',
    "Please",
    "answer",
    "yes",
    "or",
    "no",
    ".",
    "Yes",
    "No",
    "a",
    "hat",
    "on",
    "bunny",
]
SEED = 0
VISION = dict(
    hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2, image_size=32, patch_size=8
)


@pytest.fixture(scope="session")
def offline():
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HF_HUB_OFFLINE", "1")
        mp.setenv("TRANSFORMERS_OFFLINE", "1")
        yield


def image_processor():
    from transformers import CLIPImageProcessor

    return CLIPImageProcessor(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32})


@pytest.fixture(scope="session")
def tiny_clip(tmp_path_factory, offline):
    """A random CLIP with a byte-level vocabulary (no merges), saved with its processor; returns (dir, model, proc)."""
    from transformers import CLIPConfig, CLIPModel, CLIPProcessor

    from benchmarks.tiny_diffusion import byte_tokenizer

    folder = tmp_path_factory.mktemp("tiny_clip")
    tokenizer, vocab = byte_tokenizer(folder)
    processor = CLIPProcessor(image_processor=image_processor(), tokenizer=tokenizer)
    config = CLIPConfig(
        text_config=dict(
            vocab_size=len(vocab),
            hidden_size=32,
            intermediate_size=64,
            num_hidden_layers=2,
            num_attention_heads=2,
            max_position_embeddings=77,
            # CLIP pools the text at the first eos_token_id; the default (49407) is not in this vocab
            bos_token_id=vocab.index("<|startoftext|>"),
            eos_token_id=vocab.index("<|endoftext|>"),
        ),
        vision_config=VISION,
        projection_dim=16,
    )
    torch.manual_seed(SEED)
    model = CLIPModel(config).eval()
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder, model, processor


def tiny_llava_processor(chat_template: str | None = None):
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import LlavaProcessor, PreTrainedTokenizerFast

    backend = Tokenizer(models.WordLevel(vocab={w: i for i, w in enumerate(WORDS)}, unk_token="<unk>"))
    backend.pre_tokenizer = pre_tokenizers.Whitespace()
    tokenizer = PreTrainedTokenizerFast(
        tokenizer_object=backend,
        unk_token="<unk>",
        pad_token="<pad>",
        additional_special_tokens=["<image>", "<|user|>", "<|assistant|>"],
    )
    # CLIP's vision tower gives 1 CLS + (32/8)^2 patch features; the "default" strategy drops the CLS on both sides
    return LlavaProcessor(
        image_processor=image_processor(),
        tokenizer=tokenizer,
        patch_size=VISION["patch_size"],
        vision_feature_select_strategy="default",
        num_additional_image_tokens=1,
        chat_template=chat_template,
    )


@pytest.fixture(scope="session")
def tiny_llava(tmp_path_factory, offline):
    """A random LLaVA (CLIP vision tower + 2-layer Llama), saved twice: plain and with a chat template."""
    from transformers import CLIPVisionConfig, LlamaConfig, LlavaConfig, LlavaForConditionalGeneration

    config = LlavaConfig(
        vision_config=CLIPVisionConfig(**VISION),
        text_config=LlamaConfig(
            vocab_size=len(WORDS),
            hidden_size=32,
            intermediate_size=64,
            num_hidden_layers=2,
            num_attention_heads=2,
            num_key_value_heads=2,
            pad_token_id=WORDS.index("<pad>"),
        ),
        image_token_index=WORDS.index("<image>"),
        vision_feature_select_strategy="default",
    )
    torch.manual_seed(SEED)
    model = LlavaForConditionalGeneration(config).eval()
    plain, chat = tmp_path_factory.mktemp("tiny_llava"), tmp_path_factory.mktemp("tiny_llava_chat")
    processor = tiny_llava_processor()
    for folder, proc in ((plain, processor), (chat, tiny_llava_processor(CHAT_TEMPLATE))):
        model.save_pretrained(folder)
        proc.save_pretrained(folder)
    return plain, chat, model, processor





@pytest.fixture(scope="session")
def tiny_sd(tmp_path_factory, offline):
    """A random latent pipeline (StableDiffusionPipeline, VAE 64 px -> 4 x 32 x 32 latents), saved; its folder."""
    from benchmarks.tiny_diffusion import save_tiny_sd

    return save_tiny_sd(tmp_path_factory.mktemp("tiny_sd"), SEED)


@pytest.fixture(scope="session")
def tiny_if(tmp_path_factory, offline):
    """A random pixel pipeline (IFPipeline, 3 -> 6 channels with the learned variance, 32 px), saved; its folder."""
    from benchmarks.tiny_diffusion import save_tiny_if

    return save_tiny_if(tmp_path_factory.mktemp("tiny_if"), SEED)
