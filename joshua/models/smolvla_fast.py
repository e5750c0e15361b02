"""A faster sampler for a loaded SmolVLAPolicy: the same function as `VLAFlowMatching.sample_actions`.

Why it exists: stock SmolVLA inference is launch-bound on a GPU. Every one of the flow-matching steps
re-runs the action expert through a `DynamicCache` (append, then crop), re-projects the cached
vision-language keys/values through the expert's cross-attention `k_proj`/`v_proj` in every
cross-attention layer, and attends with an eager fp32 softmax, all from Python. This module computes
the same quantities from the policy's own modules and weights (nothing is re-trained or re-shaped):

- the vision-language prefix runs once per chunk and fills a *static* KV cache: per self-attention
  layer a buffer [prefix K/V | suffix slot], per cross-attention layer the expert's projections of
  the prefix K/V (they do not change across flow steps, so they are computed once, not num_steps times);
- attention goes through `scaled_dot_product_attention` (fused kernels), with GQA heads expanded once;
- optional bfloat16 for the transformer weights, with the residual stream, norms, RoPE, time
  embedding, action projections and the Euler integration kept in float32;
- optional CUDA graph: the whole chunk (vision tower, VLM prefix, all flow steps) is captured once
  per input shape and replayed, which removes thousands of kernel launches per chunk;
- optional `torch.compile` of the prefix and step functions (before capture).

What is reused from LeRobot rather than rewritten: the policy's modules (SigLIP encoder layers,
connector, embeddings, RMSNorms, MLPs, projections), `SmolVLAPolicy.prepare_images/prepare_state`,
`make_att_2d_masks` and `create_sinusoidal_pos_embedding`. The RoPE here follows SmolVLA's
`apply_rope` (max_wavelength 10 000 on absolute positions). Tests compare this sampler with
`predict_action_chunk` on the same weights and noise (float32: equal to ~1e-5).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor

log = logging.getLogger(__name__)

DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16, "float16": torch.float16}


def resolve_dtype(name: str) -> torch.dtype:
    """'float32' (default for ''), 'bfloat16', 'float16' → torch dtype; other names are an error."""
    if name in ("", None):
        return torch.float32
    if name not in DTYPES:
        raise ValueError(f"ai.model.smolvla.dtype {name!r} is not supported; allowed: {', '.join(DTYPES)}")
    return DTYPES[name]


def rope_tables(positions: Tensor, head_dim: int, max_wavelength: float = 10_000.0) -> tuple[Tensor, Tensor]:
    """cos/sin (B, L, 1, head_dim/2) in float32 for SmolVLA's `apply_rope` at these positions."""
    half = head_dim // 2
    freq_exponents = (2.0 / head_dim) * torch.arange(half, dtype=torch.float32, device=positions.device)
    timescale = max_wavelength**freq_exponents
    radians = positions[..., None].to(torch.float32) / timescale[None, None, :]
    radians = radians[..., None, :]
    return torch.cos(radians), torch.sin(radians)


def apply_rope(x: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """Rotate x (B, L, H, D) by precomputed tables, in float32, returned in x's dtype."""
    dtype = x.dtype
    x = x.to(torch.float32)
    x1, x2 = x.chunk(2, dim=-1)
    return torch.cat([x1 * cos - x2 * sin, x2 * cos + x1 * sin], dim=-1).to(dtype)


def rms_norm(norm: torch.nn.Module, x: Tensor) -> Tensor:
    """LlamaRMSNorm's arithmetic in float32 regardless of the weight's dtype (one fused op)."""
    weight = getattr(norm, "_joshua_fp32_weight", None)
    if weight is None:
        weight = norm.weight.float()
    return F.rms_norm(x.float(), (x.shape[-1],), weight, norm.variance_epsilon)


def expand_heads(x: Tensor, groups: int) -> Tensor:
    """(B, L, KV, D) → (B, KV*groups, L, D): GQA heads expanded as SmolVLA's eager attention does."""
    x = x.transpose(1, 2)
    return x.repeat_interleave(groups, dim=1) if groups > 1 else x


@dataclass
class _Shapes:
    batch: int
    lang: int
    images: int


class FastSmolVLASampler:
    """Chunk sampler over a SmolVLAPolicy's modules; `sample(batch, noise)` ≡ `predict_action_chunk`."""

    def __init__(
        self,
        policy,
        dtype: torch.dtype = torch.float32,
        cuda_graph: bool = False,
        compile: bool = False,
        num_steps: int = 0,
    ):
        self.policy = policy
        self.cfg = policy.config
        self.flow = policy.model
        vwe = self.flow.vlm_with_expert
        self.vwe = vwe
        self.vlm = vwe.get_vlm_model()
        self.dtype = dtype
        self.device = next(policy.parameters()).device
        self.num_steps = int(num_steps or self.cfg.num_steps)
        if getattr(self.cfg, "rtc_config", None) is not None and self.cfg.rtc_config.enabled:
            raise ValueError("real-time chunking (rtc_config.enabled) is not supported by the fast sampler")
        if self.cfg.prefix_length > 0:
            raise ValueError("prefix_length > 0 (padded prefix) is not supported by the fast sampler")

        text_cfg = vwe.config.text_config
        self.heads = text_cfg.num_attention_heads
        self.kv_heads = text_cfg.num_key_value_heads
        self.groups = self.heads // self.kv_heads
        self.head_dim = text_cfg.head_dim
        self.chunk = self.cfg.chunk_size
        models = [self.vlm.text_model, vwe.lm_expert]
        self.vlm_layers, self.expert_layers = vwe.get_model_layers(models)
        n = vwe.self_attn_every_n_layers
        cross = "cross" in vwe.attention_mode
        self.self_attn = [(not cross) or (n > 0 and i % n == 0) for i in range(vwe.num_vlm_layers)]

        if dtype != torch.float32:
            # Transformer weights in the low dtype; embeddings/projections around them stay float32.
            self.vlm.to(dtype)
            vwe.lm_expert.to(dtype)
        for module in [*self.vlm.text_model.modules(), *vwe.lm_expert.modules()]:
            if hasattr(module, "variance_epsilon") and hasattr(module, "weight"):
                module._joshua_fp32_weight = module.weight.detach().float()  # read by rms_norm
        self._pos_ids: dict[tuple[int, int], Tensor] = {}
        self._step_time = self._time_embeddings()
        self._prefix_fn = self._prefix
        self._step_fn = self._step
        if compile:  # one graph for the prefix, one for a flow step (reused by every step)
            self._prefix_fn = torch.compile(self._prefix, dynamic=False)
            self._step_fn = torch.compile(self._step, dynamic=False)
        self.cuda_graph = bool(cuda_graph) and self.device.type == "cuda"
        self._graphs: dict[tuple, tuple[torch.cuda.CUDAGraph, dict[str, Tensor], Tensor]] = {}

    # ----------------------------------------------------------------------------------------- inputs
    def prepare(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """Policy batch (after the preprocessor) → the sampler's tensors, via LeRobot's own helpers."""
        from lerobot.utils.constants import OBS_LANGUAGE_ATTENTION_MASK, OBS_LANGUAGE_TOKENS

        batch = self.policy._prepare_batch(dict(batch))
        images, img_masks = self.policy.prepare_images(batch)
        return {
            "images": torch.stack(images, dim=0),
            "img_masks": torch.stack(img_masks, dim=0),
            "lang_tokens": batch[OBS_LANGUAGE_TOKENS],
            "lang_masks": batch[OBS_LANGUAGE_ATTENTION_MASK].bool(),
            "state": self.policy.prepare_state(batch),
        }

    def _time_embeddings(self) -> list[Tensor]:
        """The sinusoidal time embedding of each Euler step (t = 1, 1-dt, ...), float32 (1, E)."""
        from lerobot.policies.common.vla_utils import create_sinusoidal_pos_embedding

        dt = -1.0 / self.num_steps
        out = []
        for step in range(self.num_steps):
            t = torch.tensor([1.0 + step * dt], dtype=torch.float32, device=self.device)
            emb = create_sinusoidal_pos_embedding(
                t, self.vwe.expert_hidden_size, self.cfg.min_period, self.cfg.max_period, device=self.device
            )
            out.append(emb.to(torch.float32))
        return out

    def _vision_positions(self, height: int, width: int) -> Tensor:
        """SmolVLMVisionEmbeddings' position ids for a full (unpadded) image, computed once per size."""
        key = (height, width)
        if key not in self._pos_ids:
            emb = self.vlm.vision_model.embeddings
            # SmolVLMVisionEmbeddings.forward's bucketing for an all-valid patch mask, done once here:
            # the module's own version indexes with a boolean mask (a host sync, not capturable).
            boundaries = torch.arange(
                1 / emb.num_patches_per_side, 1.0, 1 / emb.num_patches_per_side, device=self.device
            )
            nb_h, nb_w = height // emb.patch_size, width // emb.patch_size
            h_idx = torch.arange(nb_h, device=self.device, dtype=torch.float32) * (1.0 / nb_h)
            w_idx = torch.arange(nb_w, device=self.device, dtype=torch.float32) * (1.0 / nb_w)
            h_idx = torch.clamp(h_idx, max=1.0 - 1e-6)  # float32 always: the grid of the fp32 model
            w_idx = torch.clamp(w_idx, max=1.0 - 1e-6)
            bh = torch.bucketize(h_idx, boundaries, right=True)
            bw = torch.bucketize(w_idx, boundaries, right=True)
            self._pos_ids[key] = (bh[:, None] * emb.num_patches_per_side + bw[None, :]).reshape(1, -1)
        return self._pos_ids[key]

    # ----------------------------------------------------------------------------------------- prefix
    def _embed_image(self, img: Tensor) -> Tensor:
        vision = self.vlm.vision_model
        emb = vision.embeddings
        x = emb.patch_embedding(img.to(self.dtype)).flatten(2).transpose(1, 2)
        x = x + emb.position_embedding(self._vision_positions(img.shape[2], img.shape[3]))
        for layer in vision.encoder.layers:
            x = layer(x, attention_mask=None)
            x = x[0] if isinstance(x, tuple) else x
        x = vision.post_layernorm(x)
        return self.vlm.connector(x)

    def _bias(self, mask: Tensor) -> Tensor:
        """Boolean keep-mask → additive bias (0 / -inf) in the attention dtype, built once per chunk."""
        bias = torch.zeros(mask.shape, dtype=self.dtype, device=mask.device)
        return bias.masked_fill(~mask, float("-inf"))

    def _attend(self, q: Tensor, k: Tensor, v: Tensor, mask: Tensor) -> Tensor:
        """q (B, H, Lq, D), k/v (B, H, Lk, D), additive mask (B, 1, Lq, Lk) → (B, Lq, H*D)."""
        out = F.scaled_dot_product_attention(q, k.to(q.dtype), v.to(q.dtype), attn_mask=mask)
        return out.transpose(1, 2).reshape(q.shape[0], q.shape[2], -1)

    def _layer_tail(self, layer, h: Tensor, att: Tensor) -> Tensor:
        """o_proj + residual + post-attention norm + MLP + residual (residual stream in float32)."""
        h = h + layer.self_attn.o_proj(att.to(self.dtype)).float()
        mlp_in = rms_norm(layer.post_attention_layernorm, h).to(self.dtype)
        return h + layer.mlp(mlp_in).float()

    def _qkv(self, layer, h: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        x = rms_norm(layer.input_layernorm, h).to(self.dtype)
        shape = (*x.shape[:-1], -1, self.head_dim)
        attn = layer.self_attn
        return attn.q_proj(x).view(shape), attn.k_proj(x).view(shape), attn.v_proj(x).view(shape)

    def _prefix(
        self, images: Tensor, img_masks: Tensor, lang_tokens: Tensor, lang_masks: Tensor, state: Tensor
    ) -> tuple[list[Tensor], list[Tensor], Tensor, Tensor]:
        """Vision + language + state through the VLM layers: per-layer K/V for the flow steps.

        Returns (keys, values) per layer, as the expert reads them ((B, H, P, D): prefix K/V for
        self-attention layers, the expert's projections of them for cross-attention layers), the
        prefix padding mask (B, P) and the number of valid prefix tokens (B, 1).
        """
        from lerobot.policies.common.vla_utils import make_att_2d_masks

        embs, pads = [], []
        for img, img_mask in zip(images, img_masks, strict=True):
            img_emb = self._embed_image(img).float()
            img_emb = img_emb * math.sqrt(img_emb.shape[-1])
            embs.append(img_emb)
            pads.append(img_mask[:, None].expand(img_emb.shape[0], img_emb.shape[1]))
        lang = self.vwe.embed_language_tokens(lang_tokens).float()
        embs.append(lang * math.sqrt(lang.shape[-1]))
        pads.append(lang_masks)
        state_emb = self.flow.state_proj(state.float())[:, None, :]
        embs.append(state_emb)
        pads.append(torch.ones(state_emb.shape[:2], dtype=torch.bool, device=state.device))
        h = torch.cat(embs, dim=1)
        pad = torch.cat(pads, dim=1)
        batch, plen = pad.shape
        ar = torch.zeros(batch, plen, dtype=torch.long, device=pad.device)
        ar[:, -1] = 1  # image and language tokens attend to each other, not to the state token
        att = make_att_2d_masks(pad, ar) | ~pad[:, :, None]  # padded queries attend anywhere (unused, finite)
        att = self._bias(att[:, None])
        positions = torch.cumsum(pad, dim=1) - 1
        cos, sin = rope_tables(positions, self.head_dim)

        keys, values = [], []
        last = len(self.vlm_layers) - 1
        for i, layer in enumerate(self.vlm_layers):
            q, k, v = self._qkv(layer, h)
            q, k = apply_rope(q, cos, sin), apply_rope(k, cos, sin)
            k_all, v_all = expand_heads(k, self.groups), expand_heads(v, self.groups)
            expert = self.expert_layers[i]
            if self.self_attn[i] or expert is None:
                # [prefix K/V | a slot the flow steps overwrite with the suffix K/V]: a static KV cache
                slot = (batch, self.heads, self.chunk, self.head_dim)
                keys.append(torch.cat([k_all, k_all.new_zeros(slot)], dim=2))
                values.append(torch.cat([v_all, v_all.new_zeros(slot)], dim=2))
            else:  # the expert cross-attends through its own k/v projections of the (post-RoPE) prefix K/V
                proj = expert.self_attn
                flat_k = k.reshape(batch, plen, -1).to(proj.k_proj.weight.dtype)
                flat_v = v.reshape(batch, plen, -1).to(proj.v_proj.weight.dtype)
                keys.append(
                    expand_heads(proj.k_proj(flat_k).view(batch, plen, -1, self.head_dim), self.groups)
                )
                values.append(
                    expand_heads(proj.v_proj(flat_v).view(batch, plen, -1, self.head_dim), self.groups)
                )
            if i == last:
                break  # the last layer's output feeds nothing the flow steps read
            h = self._layer_tail(layer, h, self._attend(q.transpose(1, 2), k_all, v_all, att))
        valid = pad.sum(dim=-1, keepdim=True)
        return keys, values, pad, valid

    # ------------------------------------------------------------------------------------ flow steps
    def _denoise(
        self,
        x: Tensor,
        keys: list[Tensor],
        values: list[Tensor],
        prefix_pad: Tensor,
        valid: Tensor,
    ) -> Tensor:
        """All Euler steps from noise x (B, T, A) at t=1 to actions at t=0 (float32)."""
        batch, steps = x.shape[0], self.chunk
        device = x.device
        arange = torch.arange(steps, device=device)
        rope_self = rope_tables(valid + arange[None, :], self.head_dim)
        rope_cross = rope_tables(arange[None, :].expand(batch, steps), self.head_dim)
        causal = torch.ones(steps, steps, dtype=torch.bool, device=device).tril()
        mask_cross = prefix_pad[:, None, None, :].expand(batch, 1, steps, prefix_pad.shape[1])
        mask_self = torch.cat([mask_cross, causal[None, None].expand(batch, 1, steps, steps)], dim=-1)
        mask_cross, mask_self = self._bias(mask_cross), self._bias(mask_self)
        dt = -1.0 / self.num_steps
        for step in range(self.num_steps):
            v_t = self._step_fn(
                x, self._step_time[step], keys, values, rope_self, rope_cross, mask_self, mask_cross
            )
            x = x + dt * v_t
        return x

    def _step(
        self,
        x: Tensor,
        time_emb: Tensor,
        keys: list[Tensor],
        values: list[Tensor],
        rope_self: tuple[Tensor, Tensor],
        rope_cross: tuple[Tensor, Tensor],
        mask_self: Tensor,
        mask_cross: Tensor,
    ) -> Tensor:
        """The velocity v_t of one flow step: the action expert over the cached prefix."""
        batch, steps = x.shape[0], self.chunk
        flow = self.flow
        action_emb = flow.action_in_proj(x)
        time_emb = time_emb[:, None, :].expand_as(action_emb)
        h = flow.action_time_mlp_out(
            F.silu(flow.action_time_mlp_in(torch.cat([action_emb, time_emb], dim=2)))
        )
        for i, layer in enumerate(self.expert_layers):
            if layer is None:
                continue
            if self.self_attn[i]:
                q, k, v = self._qkv(layer, h)
                q, k = apply_rope(q, *rope_self), apply_rope(k, *rope_self)
                kv_shape = (batch, self.kv_heads, self.groups, steps, self.head_dim)
                # write the suffix K/V into the cache's slot (in place; the prefix part stays)
                keys[i][:, :, -steps:].view(kv_shape).copy_(k.transpose(1, 2)[:, :, None].expand(kv_shape))
                values[i][:, :, -steps:].view(kv_shape).copy_(v.transpose(1, 2)[:, :, None].expand(kv_shape))
                out = self._attend(q.transpose(1, 2), keys[i], values[i], mask_self)
            else:
                x_norm = rms_norm(layer.input_layernorm, h).to(self.dtype)
                q = layer.self_attn.q_proj(x_norm).view(batch, steps, -1, self.head_dim)
                q = apply_rope(q, *rope_cross)
                out = self._attend(q.transpose(1, 2), keys[i], values[i], mask_cross)
            h = self._layer_tail(layer, h, out)
        h = rms_norm(self.vwe.lm_expert.norm, h)
        return flow.action_out_proj(h[:, -steps:].float())

    # ---------------------------------------------------------------------------------------- public
    def _run(self, inputs: dict[str, Tensor], noise: Tensor) -> Tensor:
        self._vision_positions(
            inputs["images"].shape[-2], inputs["images"].shape[-1]
        )  # cached, outside compile
        keys, values, pad, valid = self._prefix_fn(
            inputs["images"],
            inputs["img_masks"],
            inputs["lang_tokens"],
            inputs["lang_masks"],
            inputs["state"],
        )
        return self._denoise(noise.to(torch.float32, copy=True), keys, values, pad, valid)

    def _graph_for(self, inputs: dict[str, Tensor], noise: Tensor):
        key = tuple((name, tuple(t.shape), t.dtype) for name, t in sorted(inputs.items())) + (
            tuple(noise.shape),
        )
        if key in self._graphs:
            return self._graphs[key]
        static = {name: t.clone() for name, t in inputs.items()}
        static["noise"] = noise.clone().float()
        stream = torch.cuda.Stream()
        stream.wait_stream(torch.cuda.current_stream())
        with torch.cuda.stream(stream):
            for _ in range(3):  # warm-up: allocator, cuBLAS handles, compiled kernels
                self._run(static, static["noise"])
        torch.cuda.current_stream().wait_stream(stream)
        graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(graph):
            out = self._run(static, static["noise"])
        log.info("captured a CUDA graph for chunk inputs %s", {k: tuple(v.shape) for k, v in inputs.items()})
        self._graphs[key] = (graph, static, out)
        return self._graphs[key]

    @torch.inference_mode()
    def sample(self, batch: dict[str, Tensor], noise: Tensor) -> Tensor:
        """A chunk (B, chunk_size, action_dim) in the policy's normalised action space (float32)."""
        inputs = self.prepare(batch)
        if self.cuda_graph:
            graph, static, out = self._graph_for(inputs, noise)
            for name, tensor in inputs.items():
                static[name].copy_(tensor)
            static["noise"].copy_(noise)
            graph.replay()
            actions = out.clone()
        else:
            actions = self._run(inputs, noise)
        actions = actions[:, :, : self.cfg.action_feature.shape[0]]
        if self.cfg.adapt_to_pi_aloha:
            actions = self.policy._pi_aloha_encode_actions(actions)
        return actions
