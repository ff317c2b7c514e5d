"""The checkpoint contract: what a training checkpoint carries besides the weights.

Sampling, refinement and fine-tuning need the model config, the tokenizer and the data
settings that made the tokens; `CheckpointInfo` holds them, the LightningModule writes
it into every checkpoint (`save_info`) and everything that reads a checkpoint goes
through `read_checkpoint` here, so the layout lives in this module only. The tokenizer's
JSON is embedded, so a checkpoint needs no cache folder.
"""

from __future__ import annotations

import hashlib
import pickle
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import torch

from armesh.errors import InputError
from armesh.model.network import GPT, GPTConfig
from armesh.tokens.tokenizers import tokenizer_from_json

__all__ = ["CheckpointInfo", "CheckpointError", "save_info", "read_checkpoint",
           "load_checkpoint", "load_weights"]

INFO_KEY = "armesh"  # the checkpoint entry holding CheckpointInfo as a plain dict


class CheckpointError(InputError):
    """A file that is not a usable armesh checkpoint; the message starts with its path."""


@dataclass
class CheckpointInfo:
    model: dict  # GPTConfig fields, vocab_size included
    tokenizer_json: str  # the cache's tokenizer.json (BPETokenizer or FaceTokenizer to_json)
    tokenizer_sha256: str  # the tokenizer's sha256, the hash of tokenizer_json
    penalties: tuple  # GSlim VEF penalties of the training tokens (refinement reuses them)
    categories: list  # category names, in the order of the category tokens
    conditional: bool
    n_categories: int  # category tokens after BOS; 0 for an unconditional model
    cache_key: str
    cache_dir: str
    # |coordinate| of every training vertex, decoded; samplers keep generated vertices
    # inside it (None: checkpoints from before the bound, sampled unbounded)
    bound: float | None = None
    # the run's sampling defaults (temperature, top_k, top_p) for generate, refine and
    # the sampling callbacks; options given on the command line win
    sampling: dict = field(default_factory=dict)
    # the tokenization (armesh.tokens.tokenizers): "psc" (BPE over PSC tokens), or a
    # face-order baseline ("face_order", "bpt") on its own ids
    tokenizer_kind: str = "psc"
    # the grid (cells per axis) the training shapes were snapped to before GSlim
    # (data.quantize); refinement snaps its input to it. None: coordinates as given
    quantize: int | None = None

    def __post_init__(self):
        self.penalties = tuple(self.penalties)
        self.categories = list(self.categories)

    def tokenizer(self, origin: str = "the checkpoint's tokenizer"):
        """The BPETokenizer of a psc model, else its FaceTokenizer."""
        return tokenizer_from_json(self.tokenizer_kind, self.tokenizer_json, origin=origin)

    @property
    def is_psc(self) -> bool:
        return self.tokenizer_kind == "psc"

    @classmethod
    def from_dict(cls, d: dict) -> "CheckpointInfo":
        # unknown keys are ignored so that checkpoints of a newer version still load
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def save_info(checkpoint: dict, info: CheckpointInfo) -> None:
    """Write `info` into a Lightning checkpoint dict (from `on_save_checkpoint`)."""
    checkpoint[INFO_KEY] = {**asdict(info), "penalties": list(info.penalties)}


def _legacy_info(checkpoint: dict) -> CheckpointInfo:
    """Checkpoints written before the contract: model config and data_info among the
    hyperparameters, the tokenizer JSON beside them (or, older still, only its path)."""
    from armesh.geometry.gslim import GSlimSettings

    hparams = checkpoint["hyper_parameters"]
    data = hparams.get("data_info") or {}
    text = checkpoint.get("armesh_tokenizer_json")
    if text is None:
        text = Path(hparams["tokenizer"]).read_text(encoding="utf-8")
    return CheckpointInfo(
        model=dict(hparams["model"]), tokenizer_json=text,
        tokenizer_sha256=data.get("tokenizer_sha256") or _sha256(text),
        penalties=data.get("penalties") or GSlimSettings().penalties,
        categories=data.get("categories", []), conditional=bool(data.get("conditional")),
        n_categories=int(data.get("n_categories", 0)), cache_key=data.get("key", ""),
        cache_dir=data.get("cache", ""))


def read_checkpoint(path) -> tuple[dict, CheckpointInfo]:
    """(state dict of the plain GPT, contract) of a training checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
        info = (CheckpointInfo.from_dict(checkpoint[INFO_KEY]) if INFO_KEY in checkpoint
                else _legacy_info(checkpoint))
        state = {k.removeprefix("model."): v for k, v in checkpoint["state_dict"].items()
                 if k.startswith("model.")}
    except (KeyError, TypeError, AttributeError, RuntimeError, EOFError, OSError, ValueError,
            pickle.UnpicklingError) as exc:
        raise CheckpointError(f"{path}: not an armesh checkpoint "
                              f"({type(exc).__name__}: {exc})") from None
    if _sha256(info.tokenizer_json) != info.tokenizer_sha256:
        raise CheckpointError(f"{path}: the embedded tokenizer does not match its sha256")
    return state, info


def _fit(model: GPT, state: dict, path) -> GPT:
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:  # another model size, vocabulary or code version
        raise CheckpointError(f"{path}: checkpoint does not fit the model "
                              f"({str(exc).strip().splitlines()[-1].strip()})") from None
    return model


def load_weights(model: GPT, path) -> None:
    """Start `model` from a checkpoint's weights (fine-tuning)."""
    _fit(model, read_checkpoint(path)[0], path)


def load_checkpoint(path, device="cpu") -> tuple[GPT, object, CheckpointInfo]:
    """(model in eval mode on `device`, tokenizer, contract) of a training checkpoint."""
    state, info = read_checkpoint(path)
    try:
        model = GPT(GPTConfig.from_dict(info.model))
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: bad model config ({exc})") from None
    model = _fit(model, state, path).to(device).eval()
    return model, info.tokenizer(origin=f"{path}: tokenizer"), info
