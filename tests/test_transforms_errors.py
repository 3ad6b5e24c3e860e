"""Bad transforms.json input raises DatasetError naming the frame and the field, and nothing else escapes."""

import json
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nerfgym.data import load_transforms
from nerfgym.errors import DatasetError
from nerfgym.io import write_png


@pytest.fixture
def dataset(tiny_capture, tmp_path):
    """A writable copy of the tiny ground capture, and its parsed JSON."""
    dst = tmp_path / "ground"
    shutil.copytree(tiny_capture / "ground", dst)
    return dst, json.loads((dst / "transforms.json").read_text())


def _write(dst, meta):
    (dst / "transforms.json").write_text(json.dumps(meta))


def _set(key, value, frame=1):
    def mutate(meta, dst):
        meta["frames"][frame][key] = value
    return mutate


def _del(key, frame=None):
    def mutate(meta, dst):
        (meta if frame is None else meta["frames"][frame]).pop(key)
    return mutate


def _small_depth(meta, dst):
    write_png(dst / "depth" / "small.png", np.ones((5, 5), np.uint16))
    meta["frames"][2]["depth_file_path"] = "depth/small.png"


def _garbage_image(meta, dst):
    (dst / meta["frames"][0]["file_path"]).write_bytes(b"not a png")


def _no_focal(meta, dst):
    del meta["fl_x"], meta["fl_y"]


CASES = {
    "missing pose": (_del("transform_matrix", 1), r"frame 1 field 'transform_matrix': missing"),
    "pose of wrong shape": (_set("transform_matrix", [[1, 0, 0], [0, 1, 0]]), r"frame 1 .*'transform_matrix'.*shape"),
    "pose with NaN": (_set("transform_matrix", [[1, 0, 0, float("nan")], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]),
                      r"frame 1 .*'transform_matrix'.*NaN"),
    "scaled pose": (_set("transform_matrix", [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]),
                    r"frame 1 .*'transform_matrix'.*rotation"),
    "pose of strings": (_set("transform_matrix", [["a"] * 4] * 4), r"frame 1 .*'transform_matrix'"),
    "missing image": (_set("file_path", "images/nope.png"), r"frame 1 field 'file_path': file not found"),
    "undecodable image": (_garbage_image, r"frame 0 field 'file_path': cannot decode"),
    "depth of the wrong size": (_small_depth, r"frame 2 field 'depth_file_path': depth is 5 x 5"),
    "no focal length": (_no_focal, r"frame 0 field 'fl_x': missing"),
    "distortion": (_set("k1", 0.1, 0), r"frame 0 field 'k1'"),
    "focal as text": (_set("fl_x", "500", 2), r"frame 2 field 'fl_x'"),
    "size mismatch": (_set("w", 99, 1), r"frame 1 field 'w'"),
    "fisheye": (_set("camera_model", "OPENCV_FISHEYE", 0), r"frame 0 field 'camera_model'"),
    "no frames": (lambda meta, dst: meta.update(frames=[]), r"'frames'"),
}


@pytest.mark.parametrize("case", CASES)
def test_bad_input_names_frame_and_field(dataset, case):
    dst, meta = dataset
    mutate, message = CASES[case]
    mutate(meta, dst)
    _write(dst, meta)
    with pytest.raises(DatasetError, match=message):
        load_transforms(dst)


def test_valid_copy_loads(dataset):
    dst, _ = dataset
    assert len(load_transforms(dst)) == 3


def test_not_json(dataset):
    dst, _ = dataset
    (dst / "transforms.json").write_text('{"frames": [')
    with pytest.raises(DatasetError, match="not readable as JSON"):
        load_transforms(dst)
    with pytest.raises(DatasetError, match="file not found"):
        load_transforms(dst / "missing.json")


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12,
)


def _paths(node, prefix=()):
    """Every (container, key) location inside a JSON tree."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for k, v in items:
        yield (*prefix, k)
        yield from _paths(v, (*prefix, k))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_files_raise_only_dataset_errors(dataset, data):
    dst, original = dataset
    meta = json.loads(json.dumps(original))
    action = data.draw(st.sampled_from(["replace", "delete", "truncate"]))
    if action == "truncate":
        text = json.dumps(meta)
        (dst / "transforms.json").write_text(text[: data.draw(st.integers(0, len(text) - 1))])
    else:
        paths = list(_paths(meta))
        path = data.draw(st.sampled_from(paths))
        parent = meta
        for k in path[:-1]:
            parent = parent[k]
        if action == "replace":
            parent[path[-1]] = data.draw(json_values)
        else:
            del parent[path[-1]]
        _write(dst, meta)
    try:
        ds = load_transforms(dst)
    except DatasetError:
        return
    assert ds.images.dtype == np.uint8 and np.isfinite(ds.c2w).all() and np.isfinite(ds.K).all()
