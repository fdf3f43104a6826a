"""Tiny randomly initialised OWLv2, SAM2 and ViTPose models, saved as a user's weights would be.

For tests and benchmarks on machines without the real weights: :func:`save_tiny_models` builds each
network from a small config (a few hundred kilobytes in all), saves it with ``save_pretrained`` — with
its processor: a CLIP tokenizer over a byte-level vocabulary written into the folder, OWLv2's and
ViTPose's image processors, SAM2's image-processor settings — into ``owlv2/``, ``sam2/`` and
``vitpose/`` of one folder, which :class:`~tmm_prob.perception.learned.LearnedModels` (``model_dir``)
then loads through the ordinary code path.  Random weights detect arbitrary boxes; the point is to run
the real models' code, shapes and processors.

:func:`save_full_size_models` does the same at the real models' sizes (OWLv2 base-patch16 at 960
pixels, SAM 2.1 Hiera-tiny at 1024, ViTPose-B at 256 x 192): random weights, real compute, for timing.
"""

from __future__ import annotations

import json
from pathlib import Path

from .networks import no_progress_bars
from .weights import require_torch

__all__ = ["save_tiny_models", "save_full_size_models"]


def _tokenizer(folder: Path, max_length: int):
    """A CLIP tokenizer over the 256 byte-level characters (with and without ``</w>``) and no merges."""
    from tokenizers.pre_tokenizers import ByteLevel
    from transformers import CLIPTokenizer

    alphabet = sorted(ByteLevel.alphabet())
    vocab = {ch: i for i, ch in enumerate(alphabet)}
    vocab.update({ch + "</w>": len(alphabet) + i for i, ch in enumerate(alphabet)})
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "vocab.json").write_text(json.dumps(vocab))
    (folder / "merges.txt").write_text("#version: 0.2\n")
    return CLIPTokenizer(vocab=str(folder / "vocab.json"), merges=str(folder / "merges.txt"),
                         model_max_length=max_length)


def _save_owlv2(folder: Path, text: dict, vision: dict, projection_dim: int, box_grid: bool = False) -> None:
    from transformers import Owlv2Config, Owlv2ForObjectDetection, Owlv2Processor
    from transformers.models.owlv2.image_processing_pil_owlv2 import Owlv2ImageProcessorPil

    max_len = int(text.get("max_position_embeddings", 16))
    tok = _tokenizer(folder / "tokenizer_files", max_len)
    text = {**text, "vocab_size": max(len(tok), int(text.get("vocab_size", 0))), "bos_token_id": tok.bos_token_id,
            "eos_token_id": tok.eos_token_id, "pad_token_id": tok.pad_token_id}
    model = Owlv2ForObjectDetection(Owlv2Config(text_config=text, vision_config=vision, projection_dim=projection_dim))
    if box_grid:  # boxes = the patch grid (the head's bias alone), so that random weights give usable boxes
        import torch

        with torch.no_grad():
            model.box_head.dense2.weight.zero_()
            model.box_head.dense2.bias.zero_()
    size = int(vision["image_size"])
    image_processor = Owlv2ImageProcessorPil(size={"height": size, "width": size})
    processor = Owlv2Processor(image_processor=image_processor, tokenizer=tok)
    model.eval().save_pretrained(folder)
    processor.save_pretrained(folder)


def _save_sam2(folder: Path, image_size: int, backbone: dict, vision: dict, prompt: dict, decoder: dict) -> None:
    from transformers import (
        Sam2Config,
        Sam2HieraDetConfig,
        Sam2MaskDecoderConfig,
        Sam2Model,
        Sam2PromptEncoderConfig,
        Sam2VisionConfig,
    )

    bb = Sam2HieraDetConfig(image_size=[image_size, image_size], **backbone)
    config = Sam2Config(vision_config=Sam2VisionConfig(backbone_config=bb, **vision),
                        prompt_encoder_config=Sam2PromptEncoderConfig(image_size=image_size, **prompt),
                        mask_decoder_config=Sam2MaskDecoderConfig(**decoder))
    Sam2Model(config).eval().save_pretrained(folder)
    # what Sam2Processor.save_pretrained writes (it cannot be built without torchvision)
    mask = 4 * image_size // int(prompt.get("patch_size", 16))
    (folder / "preprocessor_config.json").write_text(json.dumps({
        "image_processor_type": "Sam2ImageProcessor", "processor_class": "Sam2Processor",
        "size": {"height": image_size, "width": image_size}, "mask_size": {"height": mask, "width": mask},
        "do_resize": True, "resample": 2, "do_rescale": True, "rescale_factor": 1.0 / 255.0, "do_normalize": True,
        "image_mean": [0.485, 0.456, 0.406], "image_std": [0.229, 0.224, 0.225], "do_convert_rgb": True,
    }, indent=1))


def _save_vitpose(folder: Path, image_size: tuple[int, int], backbone: dict) -> None:
    from transformers import VitPoseBackboneConfig, VitPoseConfig, VitPoseForPoseEstimation
    from transformers.models.vitpose.image_processing_pil_vitpose import VitPoseImageProcessorPil

    bb = VitPoseBackboneConfig(image_size=list(image_size), **backbone)
    VitPoseForPoseEstimation(VitPoseConfig(backbone_config=bb, num_labels=17)).eval().save_pretrained(folder)
    VitPoseImageProcessorPil(size={"height": image_size[0], "width": image_size[1]}).save_pretrained(folder)


def save_tiny_models(directory: str | Path, seed: int = 0) -> Path:
    """Build and save tiny random OWLv2, SAM2 and ViTPose models under ``directory`` (``owlv2/``, ``sam2/``,
    ``vitpose/``); returns ``directory``.

    OWLv2: 64-pixel input, 16-pixel patches (16 boxes), one text and one vision layer of width 16, a character-level
    tokenizer (queries up to 38 characters); its box
    head's last layer is zero, so that the boxes are the 4 x 4 patch grid (random class scores pick among them).
    SAM2: 64-pixel input, a five-block Hiera of width 8.  ViTPose: 64 x 48 input, one layer of width 16.
    """
    torch = require_torch()
    out = Path(directory)
    torch.manual_seed(int(seed))
    with no_progress_bars():
        _save_tiny(out)
    return out


def _save_tiny(out: Path) -> None:
    _save_owlv2(out / "owlv2",
                text=dict(hidden_size=16, intermediate_size=32, num_hidden_layers=1, num_attention_heads=2,
                          max_position_embeddings=40),  # one token per character: room for "a photo of a ..."
                vision=dict(hidden_size=16, intermediate_size=32, num_hidden_layers=1, num_attention_heads=2,
                            image_size=64, patch_size=16),
                projection_dim=16, box_grid=True)
    _save_sam2(out / "sam2", 64,
               backbone=dict(hidden_size=8, patch_stride=[4, 4], patch_kernel_size=[7, 7], patch_padding=[3, 3],
                             blocks_per_stage=[1, 1, 2, 1], embed_dim_per_stage=[8, 16, 32, 64],
                             num_attention_heads_per_stage=[1, 1, 1, 1], window_size_per_stage=[4, 4, 2, 2],
                             global_attention_blocks=[3], window_positional_embedding_background_size=[2, 2]),
               vision=dict(backbone_channel_list=[64, 32, 16, 8], backbone_feature_sizes=[[16, 16], [8, 8], [4, 4]],
                           fpn_hidden_size=16),
               prompt=dict(hidden_size=16, patch_size=16, mask_input_channels=4),
               decoder=dict(hidden_size=16, mlp_dim=32, num_hidden_layers=1, num_attention_heads=2,
                            iou_head_hidden_dim=16))
    _save_vitpose(out / "vitpose", (64, 48),
                  backbone=dict(patch_size=[16, 16], hidden_size=16, num_hidden_layers=1, num_attention_heads=2,
                                mlp_ratio=2, out_indices=[1]))


def save_full_size_models(directory: str | Path, seed: int = 0) -> Path:
    """Random models with the real ones' architectures and input sizes (for timing only), as
    :func:`save_tiny_models`: OWLv2 base-patch16 (960 pixels), SAM 2.1 Hiera-tiny (1024), ViTPose-B (256 x 192).

    About 250 M parameters in all (1 GB on disk; the tokenizer is the tiny one, so the text embedding table is small).
    """
    torch = require_torch()
    out = Path(directory)
    torch.manual_seed(int(seed))
    with no_progress_bars():
        _save_full_size(out)
    return out


def _save_full_size(out: Path) -> None:
    _save_owlv2(out / "owlv2",
                text=dict(hidden_size=512, intermediate_size=2048, num_hidden_layers=12, num_attention_heads=8,
                          max_position_embeddings=16),
                vision=dict(hidden_size=768, intermediate_size=3072, num_hidden_layers=12, num_attention_heads=12,
                            image_size=960, patch_size=16),
                projection_dim=512)
    _save_sam2(out / "sam2", 1024,  # sam2.1-hiera-tiny
               backbone=dict(hidden_size=96, blocks_per_stage=[1, 2, 7, 2], embed_dim_per_stage=[96, 192, 384, 768],
                             num_attention_heads_per_stage=[1, 2, 4, 8], window_size_per_stage=[8, 4, 14, 7],
                             global_attention_blocks=[5, 7, 9], window_positional_embedding_background_size=[7, 7]),
               vision=dict(backbone_channel_list=[768, 384, 192, 96],
                           backbone_feature_sizes=[[256, 256], [128, 128], [64, 64]], fpn_hidden_size=256),
               prompt=dict(hidden_size=256, patch_size=16),
               decoder=dict(hidden_size=256))
    _save_vitpose(out / "vitpose", (256, 192),
                  backbone=dict(patch_size=[16, 16], hidden_size=768, num_hidden_layers=12, num_attention_heads=12,
                                mlp_ratio=4, out_indices=[12]))
