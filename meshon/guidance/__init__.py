"""Diffusion guidance of Step 4: Score Distillation Sampling through a diffusers model (paper Sec. 3.4).

``config`` (what ``step4.sds`` holds), ``weights`` (where the model is, offline), ``prior`` (the
loaded model: text embeddings once, noise prediction), ``views`` (random cameras around the
region), ``sds`` (the guidance term Step 4 adds: render, then SDS).
"""
