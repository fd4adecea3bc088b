"""The output writer (irdepth.output): every file reads back exactly what was written."""
from __future__ import annotations

import numpy as np
import pytest

from irdepth.errors import InputError
from irdepth.output import OutputWriter, ReconstructionReader, depth_to_png16


def _arrays(rng, n_pix=500, n_seg=40, width=320):
    return dict(row=rng.integers(0, 240, n_pix).astype(np.int32),
                col_px=rng.uniform(0, width, n_pix),
                start=np.r_[0, np.sort(rng.integers(0, n_pix, n_seg - 1)), n_pix].astype(np.int64),
                polarity=rng.choice([-1, 1], n_seg).astype(np.int8),
                alpha=np.where(rng.uniform(size=n_seg) < 0.2, np.nan, rng.normal(0, 0.3, n_seg)),
                method=rng.integers(0, 6, n_seg).astype(np.int8),
                depth_m=rng.uniform(1, 4, n_pix).astype(np.float32),
                confidence=rng.choice([0.8, 1.0], n_pix).astype(np.float32),
                hline_row_px=np.where(rng.uniform(size=width) < 0.5, np.nan, rng.uniform(0, 240, width)),
                beta=np.float64(0.123456789), beta_predicted=np.bool_(True))


def test_lines_archive_reads_back_exactly(tmp_path):
    """Every array of lines/NNNNNN.npz comes back with its dtype, shape and values (NaN
    included); the same arrays give the same bytes."""
    rng = np.random.default_rng(3)
    arrays = _arrays(rng)
    w = OutputWriter(tmp_path / "o")
    w.write_lines(7, **arrays)
    w.write_summary(dict(complete=True))
    got = ReconstructionReader(tmp_path / "o").lines(7)
    assert sorted(got) == sorted(arrays)
    for k, v in arrays.items():
        v = np.asarray(v)
        assert got[k].dtype == v.dtype and got[k].shape == v.shape, k
        np.testing.assert_array_equal(got[k], v, err_msg=k)
    first = (tmp_path / "o" / "lines" / "000007.npz").read_bytes()
    w.write_lines(7, **arrays)
    assert (tmp_path / "o" / "lines" / "000007.npz").read_bytes() == first


def test_depth_and_line_pngs_read_back_exactly(tmp_path):
    """depth/, ir_lines/ and vis_mask/ PNGs decode to the millimetres and mask written,
    sparse and dense images alike."""
    rng = np.random.default_rng(4)
    dense = rng.uniform(0.5, 6.0, (240, 320))
    dense[rng.uniform(size=dense.shape) < 0.3] = 0.0
    dense[0, :5] = np.nan
    sparse = np.zeros((240, 320), np.uint16)
    idx = rng.integers(0, sparse.size, 800)
    sparse.flat[idx] = rng.integers(1, 65535, 800)
    mask = dense > 2.0
    w = OutputWriter(tmp_path / "o")
    w.write_depth(3, dense)
    w.write_ir_lines(9, sparse)
    w.write_vis_mask(3, mask)
    w.write_summary(dict(complete=True))
    r = ReconstructionReader(tmp_path / "o")
    np.testing.assert_array_equal(np.round(r.depth_m(3) * 1000).astype(np.uint16), depth_to_png16(dense))
    np.testing.assert_array_equal(np.round(r.ir_lines_m(9) * 1000).astype(np.uint16), sparse)
    np.testing.assert_array_equal(r.vis_mask(3), mask)
    assert r.depth_frames == [3] and r.ir_frames == [9]


def test_reader_refuses_an_unfinished_reconstruction(tmp_path):
    w = OutputWriter(tmp_path / "o")
    w.write_summary(dict(complete=False, error="stopped"))
    with pytest.raises(InputError, match="did not complete \\(stopped\\)"):
        ReconstructionReader(tmp_path / "o")


def test_depth_to_millimetres_rounds_clips_and_zeroes():
    """Millimetres rounded half to even, clipped to [0, 65535]; NaN and ±inf give 0; float32
    and float64 alike."""
    d = np.array([0.0, 0.0005, 0.0015, 1.2344, 1.2346, -0.3, 65.535, 65.6, 1e9, np.nan, np.inf, -np.inf])
    want = np.array([0, 0, 2, 1234, 1235, 0, 65535, 65535, 65535, 0, 0, 0], np.uint16)
    np.testing.assert_array_equal(depth_to_png16(d), want)
    d32 = np.array([[1.5, np.nan], [2.25, 70.0]], np.float32)
    np.testing.assert_array_equal(depth_to_png16(d32), np.array([[1500, 0], [2250, 65535]], np.uint16))
