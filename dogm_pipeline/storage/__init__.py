"""Stores of schema v1 (zarr v3): the only package of the pipeline that imports zarr."""

from dogm_pipeline.storage.overwrite import (
    check_out_path,
    check_overwrite,
    is_empty_folder,
    not_a_store,
    removal_problem,
)
from dogm_pipeline.storage.records import SceneArrays, WindowArrays
from dogm_pipeline.storage.summary import summarize_store
from dogm_pipeline.storage.validation import integrity_problems, validate_store
from dogm_pipeline.storage.zarr_store import (
    SceneWriter,
    WindowWriter,
    begin_scene,
    check_compatible,
    commit_scene,
    create_array,
    create_store,
    open_windows,
    os_error_text,
    read_root_attributes,
    read_scene_grids,
    read_window_arrays,
    remove_stale_partials,
    scene_is_committed,
    scene_is_finished,
    update_root_attributes,
    window_flags,
    write_window,
)

__all__ = [
    "SceneArrays",
    "SceneWriter",
    "WindowArrays",
    "WindowWriter",
    "begin_scene",
    "check_compatible",
    "check_out_path",
    "check_overwrite",
    "commit_scene",
    "create_array",
    "create_store",
    "integrity_problems",
    "is_empty_folder",
    "not_a_store",
    "os_error_text",
    "open_windows",
    "read_root_attributes",
    "read_scene_grids",
    "read_window_arrays",
    "removal_problem",
    "remove_stale_partials",
    "scene_is_committed",
    "scene_is_finished",
    "summarize_store",
    "update_root_attributes",
    "validate_store",
    "window_flags",
    "write_window",
]
