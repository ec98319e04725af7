from pathlib import Path

import pytest

pytest.importorskip("onnxruntime")


def test_onnx_export_matches_torch(tiny_run: Path, tmp_path: Path) -> None:
    from neuroplanner.online.export import export_onnx

    info = export_onnx(tiny_run, tmp_path / "m.onnx")
    assert info["max_abs_diff"] <= 1e-5
    assert info["inputs"] == ["obs", "h", "c", "first_obs", "seen"]
    assert (tmp_path / "m.onnx").stat().st_size > 1000
