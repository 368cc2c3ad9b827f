"""Content-addressed upload storage and building output folders."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_profiles import examples

from app import storage
from app.errors import PayloadTooLarge, UnsupportedMediaType
from app.io.header import LAZ_FORMAT_BIT


def las_bytes(point_format: int, body: bytes = b"") -> bytes:
    """A LAS-like byte string: signature, zero padding up to the point format byte, then ``body``."""
    head = bytearray(b"LASF" + bytes(storage.POINT_FORMAT_OFFSET - 4 + 1))
    head[storage.POINT_FORMAT_OFFSET] = point_format
    return bytes(head) + body


@pytest.fixture(autouse=True)
def data_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(storage.DATA_DIR_ENV, str(tmp_path / "data"))
    return tmp_path / "data"


def chunked(data: bytes, size: int) -> list[bytes]:
    return [data[i : i + size] for i in range(0, len(data), size)]


def test_stored_name_is_the_content_hash_with_extension_from_the_compressed_bit(data_dir: Path) -> None:
    plain = las_bytes(3, b"x" * 1000)
    compressed = las_bytes(3 | LAZ_FORMAT_BIT, b"y" * 1000)
    las_file = storage.store_stream(chunked(plain, 7), max_bytes=10_000)
    laz_file = storage.store_stream(chunked(compressed, 4096), max_bytes=10_000)
    assert las_file.path == data_dir / "uploads" / f"{hashlib.sha256(plain).hexdigest()}.las"
    assert laz_file.path.name == f"{hashlib.sha256(compressed).hexdigest()}.laz"
    assert las_file.path.read_bytes() == plain and las_file.size_bytes == len(plain)
    assert laz_file.sha256 == hashlib.sha256(compressed).hexdigest()


def test_same_content_twice_is_one_file(data_dir: Path) -> None:
    data = las_bytes(1, b"z" * 300)
    first = storage.store_stream([data], max_bytes=1000)
    second = storage.store_stream(chunked(data, 50), max_bytes=1000)
    assert first == second
    assert sorted(p.name for p in (data_dir / "uploads").iterdir()) == [first.path.name]


@pytest.mark.parametrize("data", [b"PK\x03\x04" + bytes(200), b"LAS", b"", b"lasf" + bytes(200)])
def test_non_las_content_is_refused_and_nothing_is_kept(data: bytes, data_dir: Path) -> None:
    with pytest.raises(UnsupportedMediaType):
        storage.store_stream(chunked(data, 2) if data else [], max_bytes=10_000)
    assert list((data_dir / "uploads").iterdir()) == []


def test_over_the_limit_is_refused_without_reading_the_rest(data_dir: Path) -> None:
    consumed = []

    def endless():
        while True:
            consumed.append(1)
            yield las_bytes(2, b"a" * 1000)

    with pytest.raises(PayloadTooLarge):
        storage.store_stream(endless(), max_bytes=5000)
    assert len(consumed) == 5  # stopped at the first chunk over the limit
    assert list((data_dir / "uploads").iterdir()) == []


def test_exactly_at_the_limit_is_accepted() -> None:
    data = las_bytes(0, b"b" * 100)
    assert storage.store_stream([data], max_bytes=len(data)).size_bytes == len(data)


@settings(max_examples=examples(25), deadline=None)
@given(body=st.binary(max_size=600), chunk=st.integers(min_value=1, max_value=300))
def test_hash_does_not_depend_on_chunking(body: bytes, chunk: int) -> None:
    data = las_bytes(6, body)
    stored = storage.store_stream(chunked(data, chunk), max_bytes=10_000)
    assert stored.sha256 == hashlib.sha256(data).hexdigest()
    assert stored.path.read_bytes() == data


def test_publish_replaces_the_building_folder_as_a_whole(data_dir: Path) -> None:
    assert storage.building_dir(7) == data_dir / "buildings" / "7"
    first = storage.staging_dir(1)
    first.mkdir(parents=True)
    (first / "old.txt").write_text("old")
    storage.publish_building_dir(first, 7)
    second = storage.staging_dir(2)
    second.mkdir(parents=True)
    (second / "summary.json").write_text("{}")
    target = storage.publish_building_dir(second, 7)
    assert sorted(p.name for p in target.iterdir()) == ["summary.json"]
    assert sorted(p.name for p in (data_dir / "buildings").iterdir()) == ["7"]


def test_data_root_default_is_inside_the_project(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(storage.DATA_DIR_ENV)
    assert storage.data_root() == Path(storage.__file__).resolve().parents[1] / ".octonav-data"
