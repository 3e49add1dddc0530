"""The model store: ``<store>/<system>/<stage>/<version>/{model.onnx,manifest.json}``.

Each ``<system>/<stage>`` folder has a ``current`` file naming the version ``bq`` serves
(the imitation-learned heads), and one file per coordination trainer (``mappo``,
``ippo``) naming the version its policy serves: a *channel* is such a pointer file. The
manifest records the feature schema the model was trained on (an older schema whose rows
are a prefix of today's is still served: ``olsf.features.READ_WIDTH``), the training data's
manifest, the command, the metrics and the sha256 of ``model.onnx``; a model whose schema
or checksum does not match refuses to load, with a message that says which.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

from olsf.features import READ_WIDTH, SCHEMA_VERSION
from olsf.stages.spec import STAGE_NAMES

MANIFEST_FORMAT = "olsf-model/1"
#: ``OLSF_MODEL_STORE`` moves it (a deployment's own models); by default the repository's.
DEFAULT_STORE = Path(os.environ.get("OLSF_MODEL_STORE") or Path(__file__).resolve().parents[2] / "model_store")


class ModelStoreError(ValueError):
    """A model that cannot be served: missing, from another feature schema, or corrupted."""


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def stage_dir(store: str | Path, system: str, stage: str) -> Path:
    if stage not in STAGE_NAMES:
        raise ModelStoreError(f"unknown stage {stage!r}; known: {', '.join(STAGE_NAMES)}")
    return Path(store) / system / stage


#: the channels of the shipped policies; a site's own model is a channel named by its user
CHANNELS = ("current", "mappo", "ippo")
CHANNEL_NAME = re.compile(r"[a-z][a-z0-9_-]{0,47}")


def check_channel(channel: str) -> str:
    """A channel is a pointer file beside the version folders: a lower-case name that no
    version can take (versions are integers or ``<channel>-<n>``)."""
    if not CHANNEL_NAME.fullmatch(channel) or re.search(r"-\d+$", channel):
        raise ModelStoreError(
            f"channel {channel!r}: a lower-case name of letters, digits, '-' and '_' (at most 48), "
            "starting with a letter and not ending in -<digits>"
        )
    return channel


def current_version(store: str | Path, system: str, stage: str, channel: str = "current") -> str:
    check_channel(channel)
    pointer = stage_dir(store, system, stage) / channel
    if not pointer.is_file():
        make = (
            f"olsf train imitate --stage {stage} --system {system}"
            if channel == "current"
            else f"olsf train {channel} --system {system}"
            if channel in CHANNELS
            else f"olsf train site --name {channel} --system {system} ..."
        )
        raise ModelStoreError(f"no {system}/{stage} model in {store} (missing {pointer}); train one with `{make}`")
    return pointer.read_text().strip()


def channels(store: str | Path, system: str, stage: str) -> list[str]:
    """The channels of one stage: its pointer files (the version folders beside them are not)."""
    folder = stage_dir(store, system, stage)
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir() if p.is_file() and CHANNEL_NAME.fullmatch(p.name))


def manifest_of(store: str | Path, system: str, stage: str, channel: str = "current") -> dict:
    """The manifest of the version ``channel`` names (the model itself not read)."""
    version = current_version(store, system, stage, channel)
    return _read_manifest(stage_dir(store, system, stage) / version, system, stage, version)


def _read_manifest(folder: Path, system: str, stage: str, version: str) -> dict:
    path = folder / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise ModelStoreError(f"{system}/{stage} version {version!r}: {path} is missing") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ModelStoreError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("version") != version or "stage" not in manifest:
        raise ModelStoreError(f"{path}: not the manifest of {system}/{stage} version {version!r}")
    return manifest


def channel_stages(store: str | Path, system: str, channel: str) -> tuple[str, ...]:
    """The stages whose ``channel`` pointer exists (a coordination run may train a subset)."""
    check_channel(channel)
    return tuple(s for s in STAGE_NAMES if (Path(store) / system / s / channel).is_file())


def unpoint(store: str | Path, system: str, stage: str, channel: str) -> None:
    """Remove ``channel``'s pointer for one stage (its versions stay); ``current`` is never removed."""
    if channel == "current":
        raise ModelStoreError("the current channel is not removed")
    (stage_dir(store, system, stage) / channel).unlink(missing_ok=True)


def load(
    store: str | Path, system: str, stage: str, version: str | None = None, channel: str = "current"
) -> tuple[bytes, dict]:
    """(model bytes, manifest) of ``version`` (default: the one ``channel`` names), checked."""
    version = version or current_version(store, system, stage, channel)
    folder = stage_dir(store, system, stage) / version
    manifest = _read_manifest(folder, system, stage, version)
    try:
        data = (folder / "model.onnx").read_bytes()
    except FileNotFoundError as exc:
        raise ModelStoreError(f"{system}/{stage} version {version!r}: {exc.filename} is missing") from None
    if manifest.get("feature_schema") not in READ_WIDTH:
        raise ModelStoreError(
            f"{system}/{stage} version {version!r} was trained on feature schema "
            f"{manifest.get('feature_schema')!r}, this code speaks {', '.join(READ_WIDTH)}: retrain it"
        )
    if manifest.get("sha256") != sha256(data):
        raise ModelStoreError(f"{folder / 'model.onnx'}: sha256 does not match its manifest (corrupted or replaced)")
    return data, manifest


def save(
    store: str | Path,
    system: str,
    stage: str,
    data: bytes,
    manifest: dict,
    version: str | None = None,
    channel: str = "current",
) -> Path:
    """Write a new version and point ``channel`` at it; the version defaults to the next integer."""
    check_channel(channel)
    root = stage_dir(store, system, stage)
    root.mkdir(parents=True, exist_ok=True)
    if version is None:
        taken = [int(p.name) for p in root.iterdir() if p.is_dir() and p.name.isdigit()]
        version = str(max(taken, default=0) + 1)
    folder = root / version
    folder.mkdir(exist_ok=True)
    (folder / "model.onnx").write_bytes(data)
    full = {
        "format": MANIFEST_FORMAT,
        "system": system,
        "stage": stage,
        "version": version,
        "feature_schema": SCHEMA_VERSION,
        "sha256": sha256(data),
        **manifest,
    }
    (folder / "manifest.json").write_text(json.dumps(full, indent=2) + "\n")
    (root / channel).write_text(version + "\n")
    return folder
