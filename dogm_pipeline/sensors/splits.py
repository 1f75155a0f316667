"""Train/val splits: official for trainval and mini, deterministic by scene name otherwise."""

from __future__ import annotations

import hashlib

_OFFICIAL = {
    "v1.0-trainval": ("train", "val"),
    "v1.0-mini": ("mini_train", "mini_val"),
    "v1.0-test": ("test",),
}

#: Fraction of scenes of an unofficial version that go to ``val`` (by a hash of the name).
VAL_FRACTION = 0.2
#: A scene of an unofficial version whose name holds this is held out for ``val`` (the
#: synthetic worlds name their validation scenes ``synth-val-NNNN``).
VAL_SCENE_MARKER = "-val-"


def hashed_split(scene_name: str, val_fraction: float = VAL_FRACTION) -> str:
    """'val' or 'train' from a SHA-1 of the scene name: stable whatever else is processed."""
    digest = hashlib.sha1(scene_name.encode()).digest()
    bucket = int.from_bytes(digest[:4], "big") / 2**32
    return "val" if bucket < val_fraction else "train"


def scene_split(version: str, scene_name: str) -> str:
    """The split of a scene.

    trainval/mini/test: the official split of ``nuscenes.utils.splits``. Any other version
    (an extract, a synthetic world): the scene's official train/val split when its name is a
    real nuScenes scene, else ``val`` when the name holds :data:`VAL_SCENE_MARKER`, else
    :func:`hashed_split`.
    """
    from nuscenes.utils.splits import create_splits_scenes

    splits = create_splits_scenes(verbose=False)
    if version in _OFFICIAL:
        for split in _OFFICIAL[version]:
            if scene_name in splits[split]:
                return split
        raise ValueError(f"scene {scene_name!r} is in no official split of {version}")
    for split in ("train", "val"):
        if scene_name in splits[split]:
            return split
    if VAL_SCENE_MARKER in scene_name:
        return "val"
    return hashed_split(scene_name)


def split_rule(version: str) -> str:
    """A one-line description of the rule :func:`scene_split` applies, for store attributes."""
    if version in _OFFICIAL:
        return f"official nuscenes.utils.splits {'/'.join(_OFFICIAL[version])}"
    return (
        "official train/val for real nuScenes scene names, else "
        f"val for names holding {VAL_SCENE_MARKER!r}, else "
        f"sha1(scene name) bucket < {VAL_FRACTION} -> val, else train"
    )
