# Evaluation of every result (paper Sec. 5 + supplementary "Quantitative Comparison").
defaults:
  - schema   # the dataclass this group maps onto (flows/config.py): types, choices, no unknown keys
  - _self_

prompt: "{accessory} on {base}"    # text scored by CLIP / VQAScore, from example.yaml's base.text and accessory.text
render:                            # grey renders, "4 manually sampled viewpoints" in the paper: a turntable here
  width: 512                       # pixels
  height: 512
  views: 4
  azimuth_offset: 30.0             # degrees; view k at azimuth_offset + 90 k around `up` (0 = facing `front`)
  elevation: 15.0                  # degrees above the horizon
  fov: 40.0                        # vertical field of view, degrees
  margin: 1.05                     # bounding-sphere radius / half the view height
  up: [0.0, 1.0, 0.0]              # the files' up axis (OBJ/glTF convention: +Y)
  front: [0.0, 0.0, 1.0]           # the side the base faces (+Z)
  albedo: [0.75, 0.55]             # grey of the base, of the accessory (paper: uniform grey; 0.75 for both = identical)
  ambient: 0.25
  background: 1.0
  threads: 0                       # 0 = all cores
semantic:
  enabled: true
  device: ${device}                # auto | cpu | cuda | cuda:<n>: the run's device
  clip:                            # CLIP score (Radford et al. 2021): cosine of image and text embeddings, 0..1
    model: openai/clip-vit-base-patch32           # hub id (must be in the local Hugging Face cache) or a local folder; null = skip
  clip_iqa:                        # CLIP-IQA (Wang et al. 2023): P("Good photo." vs "Bad photo."), 0..1
    model: openai/clip-vit-base-patch32
    prompts: [quality]
  vqa:                             # VQAScore (Lin et al. 2024): 100 * P("Yes"), with a transformers VLM
    model: llava-hf/llava-interleave-qwen-0.5b-hf
    question: 'Does this figure show "{text}"? Please answer yes or no.'
    prompt_template: "USER: <image>\n{question} ASSISTANT:"   # used when the processor has no chat template
    answer: "Yes"
