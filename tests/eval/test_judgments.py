"""Loading judgments: both formats, coordinate conventions, filtering, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from liet.data.judgments import (
    LABEL_A,
    LABEL_B,
    LABEL_E,
    NTT_IID_SIZE,
    ImageJudgments,
    JudgmentFormatError,
    Judgments,
    load_judgments,
    write_csv,
)

from ._helpers import write_ntt_csv


def test_csv_rows_columns_labels_and_weights(tmp_path):
    path = write_ntt_csv(
        tmp_path / "all.csv",
        [
            ("01_a", 466, 114, 473, 66, "A", 0.48),
            ("01_a", 12, 587, 20, 30, "B", 1.0),
            ("01_a", 100, 100, 101, 101, "E", "-0.0"),  # zero weight, written -0.0
            ("01_a", 100, 100, 101, 101, "E", 0),
            ("02_b", 10, 20, 30, 40, "e", 0.25),
            ("03_c", 10, 20, 30, 40, "A", "-0.0"),  # an image left with nothing
        ],
    )
    j = load_judgments(path)
    assert isinstance(j, Judgments)
    assert j.names == ["01_a", "02_b"]
    assert j.num_judgments == 3
    a = j["01_a"]
    assert a.labels.tolist() == [LABEL_A, LABEL_B]
    assert a.weights.tolist() == [0.48, 1.0]
    assert j["02_b"].labels.tolist() == [LABEL_E]
    # x = ROW, y = COLUMN at the native 500 x 600 reference
    ra, ca, rb, cb = j.pixels("01_a", 500, 600)
    assert ra.tolist() == [466, 12] and ca.tolist() == [114, 587]
    assert rb.tolist() == [473, 20] and cb.tolist() == [66, 30]


def test_csv_resolution_independence(tmp_path):
    path = write_ntt_csv(
        tmp_path / "j.csv", [("a", 499, 599, 0, 1, "A", 1.0), ("a", 250, 300, 3, 5, "E", 1)]
    )
    j = load_judgments(path, reference_size=NTT_IID_SIZE)  # reference 500 x 600
    ra, ca, rb, cb = j.pixels("a", 250, 300)
    assert ra.tolist() == [249, 125] and ca.tolist() == [299, 150]
    assert rb.tolist() == [0, 1] and cb.tolist() == [0, 2]
    ra, ca, _, _ = j.pixels("a", 1000, 1200)
    assert ra.tolist() == [999, 501] and ca.tolist() == [1199, 601]


def test_csv_reference_size_none_is_pixels_as_given(tmp_path):
    path = write_ntt_csv(tmp_path / "j.csv", [("a", 7, 3, 0, 9, "B", 0.5)])
    j = load_judgments(path, reference_size=None)
    assert [int(v[0]) for v in j.pixels("a", 100, 100)] == [7, 3, 0, 9]
    assert [int(v[0]) for v in j.pixels("a", 8, 10)] == [7, 3, 0, 9]
    with pytest.raises(ValueError, match="outside"):
        j.pixels("a", 5, 5)
    # a custom reference size rescales
    j2 = load_judgments(path, reference_size=(8, 10))
    assert [int(v[0]) for v in j2.pixels("a", 16, 20)] == [15, 7, 1, 19]  # pixel centres


@pytest.mark.parametrize(
    "row, message",
    [
        (("a", "x", 3, 0, 9, "A", 0.5), "Ax 'x' is not a number"),
        (("a", 1, 3, 0, 9, "Q", 0.5), "darker = 'Q'"),
        (("a", 1, 3, 0, 9, "A", "nan"), "weight 'nan' is not finite"),
        (("a", 500, 3, 0, 9, "A", 0.5), "Ax = 500 is outside"),
        (("a", 1, 3, 0, 600, "A", 0.5), "By = 600 is outside"),
        (("a", 1.5, 3, 0, 9, "A", 0.5), "not a pixel index"),
        (("a", 1, 3, 0), "4 field"),
    ],
)
def test_csv_errors_name_file_and_line(tmp_path, row, message):
    path = write_ntt_csv(tmp_path / "bad.csv", [("a", 1, 1, 2, 2, "E", 1.0), row])
    with pytest.raises(JudgmentFormatError, match=message) as e:
        load_judgments(path, reference_size=NTT_IID_SIZE)
    assert "bad.csv, line 3" in str(e.value)


def test_csv_missing_column(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("FileName,Ax,Ay,Bx,darker,weight\na,1,2,3,A,1\n")
    with pytest.raises(JudgmentFormatError, match=r"bad.csv, line 1: .*\['By'\]"):
        load_judgments(path)


def _iiw(points, comparisons):
    return {"intrinsic_points": points, "intrinsic_comparisons": comparisons}


def test_iiw_json_coordinates_labels_and_filters(tmp_path):
    points = [
        {"id": 1, "x": 0.25, "y": 0.5, "opaque": True},  # column 0.25, row 0.5
        {"id": 2, "x": 0.75, "y": 0.1, "opaque": True},
        {"id": 3, "x": 0.5, "y": 0.5, "opaque": False},
    ]
    comps = [
        {"point1": 1, "point2": 2, "darker": "1", "darker_score": 1.5},
        {"point1": 2, "point2": 1, "darker": "2", "darker_score": 0.5},
        {"point1": 1, "point2": 2, "darker": "E", "darker_score": 0.8},
        {"point1": 1, "point2": 3, "darker": "1", "darker_score": 1.0},  # non-opaque
        {"point1": 1, "point2": 2, "darker": "1", "darker_score": 0.0},  # zero weight
        {"point1": 1, "point2": 2, "darker": "1", "darker_score": -0.0},
        {"point1": 1, "point2": 2, "darker": None, "darker_score": None},  # unanswered
    ]
    (tmp_path / "img7.json").write_text(json.dumps(_iiw(points, comps)))
    j = load_judgments(tmp_path / "img7.json")
    assert j.names == ["img7"]
    assert j["img7"].labels.tolist() == [LABEL_A, LABEL_B, LABEL_E]
    assert j["img7"].weights.tolist() == [1.5, 0.5, 0.8]
    ra, ca, rb, cb = j.pixels("img7", 100, 200)
    assert (ra[0], ca[0], rb[0], cb[0]) == (50, 50, 10, 150)  # R[int(y*rows), int(x*cols)]


def test_iiw_folder_keyed_by_stem(tmp_path):
    p = [
        {"id": "a", "x": 0.1, "y": 0.1, "opaque": True},
        {"id": "b", "x": 0.9, "y": 0.9, "opaque": True},
    ]
    c = [{"point1": "a", "point2": "b", "darker": "2", "darker_score": 1.0}]
    for stem in ("100", "200"):
        (tmp_path / f"{stem}.json").write_text(json.dumps(_iiw(p, c)))
    j = load_judgments(tmp_path)
    assert j.names == ["100", "200"] and j.num_judgments == 2
    with pytest.raises(FileNotFoundError):
        load_judgments(tmp_path / "empty_dir_missing")


@pytest.mark.parametrize(
    "points, comps, message",
    [
        ([{"id": 1, "x": 0.1}], [], r"intrinsic_points\[0\]: needs keys"),
        ([{"id": 1, "x": 1.0, "y": 0.1}], [], r"must lie in \[0, 1\)"),
        (
            [{"id": 1, "x": 0.1, "y": 0.1}],
            [{"point1": 1, "point2": 9, "darker": "1", "darker_score": 1}],
            r"intrinsic_comparisons\[0\]: unknown point id 9",
        ),
        (
            [{"id": 1, "x": 0.1, "y": 0.1}],
            [{"point1": 1, "point2": 1, "darker": "A", "darker_score": 1}],
            r"darker = 'A'",
        ),
        ([{"id": 1, "x": 0.1, "y": 0.1}], [{"point1": 1, "darker": "1"}], "needs keys"),
    ],
)
def test_iiw_errors_name_file_and_key(tmp_path, points, comps, message):
    path = tmp_path / "x.json"
    path.write_text(json.dumps(_iiw(points, comps)))
    with pytest.raises(JudgmentFormatError, match=message) as e:
        load_judgments(path)
    assert "x.json" in str(e.value)


def test_iiw_invalid_json(tmp_path):
    path = tmp_path / "x.json"
    path.write_text('{"intrinsic_points": [\n  oops]}')
    with pytest.raises(JudgmentFormatError, match="x.json, line 2: invalid JSON"):
        load_judgments(path)
    path.write_text('{"intrinsic_points": []}')
    with pytest.raises(JudgmentFormatError, match="intrinsic_comparisons"):
        load_judgments(path)


def test_from_pixels_and_write_csv_round_trip(tmp_path):
    j = Judgments(
        [
            ImageJudgments.from_pixels(
                "a", [[1, 2], [3, 4]], [[5, 6], [7, 8]], [1, 0], [0.5, -0.0], (10, 10)
            ),
            ImageJudgments.from_pixels("b", [[0, 0]], [[9, 9]], [2], [2.0], (10, 10)),
        ]
    )
    assert j.num_judgments == 2  # the -0.0 weight is dropped
    write_csv(j, tmp_path / "out.csv", size=(10, 10))
    back = load_judgments(tmp_path / "out.csv", reference_size=(10, 10))
    for name in ("a", "b"):
        for x, y in zip(j.pixels(name, 10, 10), back.pixels(name, 10, 10)):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(j[name].labels, back[name].labels)
        np.testing.assert_array_equal(j[name].weights, back[name].weights)
    with pytest.raises(ValueError, match="labels"):
        ImageJudgments.from_pixels("c", [[0, 0]], [[1, 1]], [3], [1.0])
    with pytest.raises(KeyError, match="no judgments for image 'zzz'"):
        j["zzz"]


def _dataset(root, declaration=None, images=None):
    (root / "judgments").mkdir(parents=True)
    if declaration is not None:
        (root / "VERSION.json").write_text(json.dumps(declaration))
    for name, (h, w) in (images or {}).items():
        from liet.data.io import write_image

        write_image(root / "image" / f"{name}.png", np.zeros((h, w, 3)))
    return root


def test_auto_reference_reads_the_dataset_declaration(tmp_path):
    """The synthetic data declares its size and encoding: no NTT-IID rescaling, gamma."""
    root = _dataset(tmp_path / "synth", {"generator": "liet.data.synthetic",
                                         "params": {"height": 40, "width": 60}})
    path = write_ntt_csv(root / "judgments" / "all.csv", [("test_0", 39, 59, 10, 20, "A", 1.0)])
    j = load_judgments(path)
    assert j.encoding == "gamma" and j.reference.startswith("declared image size 40 x 60")
    assert [int(v[0]) for v in j.pixels("test_0", 40, 60)] == [39, 59, 10, 20]
    assert [int(v[0]) for v in j.pixels("test_0", 20, 30)] == [19, 29, 5, 10]  # rescaled
    (root / "VERSION.json").write_text(json.dumps({"encoding": "srgb", "image_size": [40, 60]}))
    assert load_judgments(path).encoding == "srgb"
    bad = write_ntt_csv(root / "judgments" / "bad.csv", [("test_0", 40, 0, 0, 0, "A", 1.0)])
    with pytest.raises(JudgmentFormatError, match=r"bad.csv, line 2: Ax = 40 is outside .*"
                                                  "declared image size 40 x 60"):
        load_judgments(bad)


def test_auto_reference_ntt_iid_names_images_or_as_given(tmp_path):
    ntt = "01_2021011409272139"
    path = write_ntt_csv(tmp_path / "all.csv", [(ntt, 466, 114, 473, 66, "A", 0.48)])
    j = load_judgments(path)  # NTT-IID's own names: its 500 x 600, whatever the folder holds
    assert j.reference == "NTT-IID's image size 500 x 600" and j.encoding is None
    assert [int(v[0]) for v in j.pixels(ntt, 250, 300)] == [233, 57, 236, 33]
    # another dataset's names: the sizes of its images
    root = _dataset(tmp_path / "mine", images={"a": (10, 20), "b": (30, 40)})
    path = write_ntt_csv(root / "judgments" / "all.csv",
                         [("a", 9, 19, 0, 0, "E", 1), ("b", 29, 39, 0, 0, "E", 1)])
    j = load_judgments(path)
    assert j.reference == f"the sizes of the images in {root / 'image'}"
    assert [int(v[0]) for v in j.pixels("a", 20, 40)] == [19, 39, 1, 1]  # pixel centres
    assert [int(v[0]) for v in j.pixels("b", 15, 20)] == [14, 19, 0, 0]
    # a file elsewhere, for that dataset: dataset_root points at it
    elsewhere = write_ntt_csv(tmp_path / "x.csv", [("a", 9, 19, 0, 0, "E", 1)])
    assert load_judgments(elsewhere).reference == "pixels of the albedos as given"
    assert load_judgments(elsewhere, dataset_root=root).reference.startswith("the sizes of")


def test_balanced_set_names(tmp_path):
    from liet.eval import find_judgments

    root = _dataset(tmp_path / "d")
    write_ntt_csv(root / "judgments" / "all.csv", [("a", 1, 1, 2, 2, "E", 1)])
    write_ntt_csv(root / "judgments" / "extracted.csv", [("a", 1, 1, 2, 2, "A", 1)])
    sets = find_judgments(root)
    assert sorted(sets) == ["all", "balanced"]
    assert sets["balanced"].source.endswith("extracted.csv")  # NTT-IID's name, an alias
    write_ntt_csv(root / "judgments" / "balanced.csv", [("a", 1, 1, 2, 2, "B", 1)])
    assert find_judgments(root)["balanced"].source.endswith("balanced.csv")  # first


def test_evaluate_reads_albedos_with_the_declared_encoding(tmp_path):
    """Stored 0.5 vs 0.53: equal as given (ratio 1.06), point A darker in linear light."""
    from liet.eval import evaluate

    root = _dataset(tmp_path / "d", {"encoding": "gamma", "image_size": [1, 2]})
    path = write_ntt_csv(root / "judgments" / "all.csv", [("p", 0, 0, 0, 1, "A", 1.0)])
    albedo = {"p": np.array([[[0.5] * 3, [0.53] * 3]])}
    assert evaluate(albedo, load_judgments(path))["whdr"] == 0.0  # decoded with gamma 2.2
    assert evaluate(albedo, load_judgments(path), encoding="linear")["whdr"] == 1.0
    assert evaluate(albedo, path)["whdr"] == 0.0  # a path is read the same way
    (root / "VERSION.json").unlink()  # nothing declared: as given
    assert evaluate(albedo, load_judgments(path, reference_size=(1, 2)))["whdr"] == 1.0
